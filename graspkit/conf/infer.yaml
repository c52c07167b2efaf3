# graspkit infer: grasps for one image -> grasp files, overlay.png, scene.glb, summary.json.
#   graspkit infer scene=data/familiar_seen/scene_000000 view=0 detector=oracle normal_source=oracle
#   graspkit infer image=rgb.png intrinsics=[600,600,319.5,239.5,640,480] T_base_from_cam=cam_pose.npy
#   graspkit infer image=<folder> intrinsics=[...] T_base_from_cam=... checkpoint=bundled   # every image in it
#   graspkit infer scene=... checkpoint=outputs/train/<run>       # a trained pipeline
#   graspkit infer scene=bundled checkpoint=bundled               # the bundled model on the sample scene
# Without checkpoint= the pipeline is composed from the groups below with untrained weights
# (useful with the oracle detector / normal source, or to check geometry and IO).
defaults:
  - representation: monograsp
  - detector: heatmap
  - normal_source: learned
  - head: dwa
  - backbone: resnet18
  - _self_

# input: a dataset scene view ...
scene: null               # scene folder (scene_XXXXXX), or 'bundled' (the sample scene)
view: 0
verify: true              # check the scene's file checksums
# ... or an image and its camera
image: null               # 8-bit RGB file, or a folder of them
intrinsics: null          # [fx, fy, cx, cy, width, height] px (OpenCV; width, height: the calibrated image size)
rescale_intrinsics: false # true: an image of another size (same aspect) is a resize: scale the intrinsics
T_base_from_cam: null     # 4x4 nested list, or a .npy path
depth: null               # optional: .npy (m) or 16-bit png (times depth_scale)
depth_scale: 0.001
platform_normal: null     # base frame; default [0, 0, 1] (scenes: the scene's)

# pipeline (the groups above are ignored with checkpoint=)
checkpoint: null          # run/model directory, or 'bundled' (graspkit/assets/model)
crop:
  radius: 24
  size: 112
  border: clip
top_k: null               # null: the pipeline's (50)
score_threshold: null     # null: the pipeline's (0.1)
approach_side: null       # null: the pipeline's; predicted | camera (the mirror approach from the camera's side) | ray (the mirror most perpendicular to the keypoint's viewing ray)
device: auto              # auto | cpu | cuda | cuda:1 ...
warmup: 0                 # untimed passes before the timed one

# outputs
output_dir: null             # null: the Hydra run directory
graspnet_frame: camera    # camera (GraspNet evaluation) | base
graspnet_height: 0.02
overlay_scale: 4
point_stride: 2
# image=<folder>
batch_size: 4
progress: true

hydra:
  job:
    name: infer
    chdir: false
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}

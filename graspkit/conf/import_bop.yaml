# graspkit import-bop: real RGB-D captures in the BOP format -> graspkit scenes (one per image).
#   graspkit import-bop /data/bop/ycbv --split test output_dir=data/ycbv_test      (root=..., split=... also work)
#   graspkit import-bop /data/bop/lmo --split test output_dir=data/lmo plane.method=objects workers=2
#   graspkit import-bop ... 'materials={1: transparent, 5: reflective}'          # obj_id -> material class
#   graspkit import-bop ... -m shard_index=0,1 num_shards=2 hydra/launcher=joblib
# Resumable: finished scenes are skipped; re-run the same command after a crash or kill.
root: null                  # the BOP dataset folder (models/, <split>/XXXXXX/)
split: null                 # e.g. test, train_real, val
output_dir: data/bop_${split}
scenes: null                # null: every BOP scene of the split; or a list of scene ids
model_scale: 0.001          # model units -> metres (BOP models are in mm)
materials: {}               # obj_id -> normal | reflective | transparent (default normal)
object_split: familiar
style_split: seen
on_missing_model: error     # error | skip (images showing objects without a mesh; listed in the summary)
max_focal_anisotropy: 0.01  # |fx - fy| / fx up to which rows are resampled to square pixels
plane:
  method: auto              # auto | ransac | objects | dataset_world
  iterations: 200
  threshold: 0.005          # m, RANSAC inlier band
  min_inlier_fraction: 0.3
  max_points: 20000
  max_object_gap: 0.02      # m: the lowest object point must lie this close to the plane
  table_margin: 0.1         # m around the objects and the plane inliers
  table_thickness: 0.04
grasps:
  n_samples: 300
  mu: 0.5
  n_rotations: 8
  opening_margin: 0.01
  keypoint_max_distance: 0.005
variant: scalar_rgb         # Mitsuba variant of the geometry pass (llvm_ad_rgb where libLLVM is installed)
seed: 0
shard_index: 0
num_shards: 1
workers: 1
progress: true

hydra:
  job:
    name: import_bop
    chdir: false
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}

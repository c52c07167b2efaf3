# graspkit train: stage-wise training of the MonoGraspNet pipeline (detector -> normals -> dwa), then
# evaluation on held-out scenes (metrics.json / metrics.md in the output directory).
#   graspkit generate n_scenes=8                           # data/familiar_seen   (training scenes)
#   graspkit generate style_split=unseen n_scenes=4        # data/familiar_unseen (held-out scenes)
#   graspkit train                                         # preset=quick: minutes on a laptop CPU
#   graspkit train preset=paper                            # the paper's networks and schedules (GPU)
#   graspkit train -m normal_source=learned,none backbone=resnet18,convnext_atto hydra/launcher=joblib
#        -> multirun/train/<date>/metrics_table.md (+ .csv): one comparable table for the sweep
#   torchrun --nproc_per_node 2 -m graspkit.train ...      # DDP (gloo on CPU, nccl on CUDA)
#   graspkit train resume=true hydra.run.dir=<run dir>      # continue an interrupted run
#   (python -m graspkit.train ... runs the same app)
defaults:
  - representation: monograsp
  - detector: heatmap
  - normal_source: learned
  - head: dwa
  - backbone: resnet18
  - _self_
  - preset: quick           # quick | paper | cpu: optimisation settings (conf/preset/*.yaml), applied last
  # a preset's options for one component choice (conf/preset/components/<preset>_<slot>_<choice>.yaml),
  # merged only when that component is selected (e.g. DLA-34 for detector=heatmap under preset=paper)
  - optional preset/components@detector.options: ${preset}_detector_${detector}
  - optional preset/components@normal_source.options: ${preset}_normal_source_${normal_source}
  - optional preset/components@head.options: ${preset}_head_${head}

data:
  train: data/familiar_seen
  test: data/familiar_unseen      # held-out root; null: no evaluation
  heatmap_stride: 4
  heatmap_radius: 2         # Gaussian target window half-width, cells
  depth_source: gt                # gt | sensor
  num_workers: 0
  verify: true
  labels: verified          # verified (physics-checked grasps, format v2) | collision_free (all, as before)
  approach_side: any        # any | rightward: one of each mirror pair of tilted approaches (training root only)
  depth_margin: 0.0         # m: train on labels whose executed grasp still clears the scene this much deeper (training root only)
  margin_member: camera     # camera | label: the executed grasp is the camera-side mirror member, or the label itself

crop:
  radius: 24                # window (2r+1)^2 px around each keypoint
  size: 112                 # RoI Align output side (the preset may change it)
  border: clip              # clip | pad
top_k: 50
score_threshold: 0.1
approach_side: predicted  # predicted | camera | ray: of the mirror approaches phi / pi - phi, the one from the camera's side / most perpendicular to the viewing ray (with head.options.mirror_angles)

train:
  stages: [detector, normals, dwa]
  dwa_normals: gt           # gt | source: normal channels of the DWA training crops
  init:                     # slot -> saved pipeline (run/model dir): start that component from its weights
    detector: null
    normal_source: null
    head: null
  augment:                  # photometric augmentation of the training images (graspkit.train.augment); 0 = off
    brightness: 0.0
    contrast: 0.0
    saturation: 0.0
    noise_std: 0.0
  max_steps: null           # stop after this many optimizer steps (checkpointed; resume=true continues)
  checkpoint_every_n_steps: null
  keep_checkpoints: 2
  val_every_n_epochs: 1
  log_every_n_steps: 1
  find_unused_parameters: false

eval:
  enabled: true
  radius_px: 4.0
  batch_size: 4
  objective: depth_rmse_m   # the overall metric the app returns (for sweepers)

seed: 0
device: auto                # auto | cpu | cuda | cuda:N
deterministic: false
threads: null               # torch.set_num_threads
resume: false
progress: true
output_dir: null            # null: the Hydra job directory

hydra:
  job:
    name: train
    chdir: false
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  callbacks:
    metrics_table:
      _target_: graspkit.train.callbacks.MetricsTableCallback
      metrics_file: metrics.json
      name: metrics_table

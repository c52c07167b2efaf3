# graspkit generate: synthetic photometrically challenging scenes with MonoGraspNet labels.
#   graspkit generate n_scenes=20 views=4                          # one process
#   graspkit generate workers=2                                    # a process pool on one machine
#   graspkit generate -m shard_index=0,1 num_shards=2 hydra/launcher=joblib      # shards in parallel
#   graspkit generate -m 'shard_index=range(0,16)' num_shards=16 hydra/launcher=submitit_slurm
# Resumable: finished scenes are skipped; re-run the same command after a crash or kill.
output_dir: data/${object_split}_${style_split}
n_scenes: 8
first_scene: 0
seed: 0
object_split: familiar      # familiar | unfamiliar (held-out object families)
style_split: seen           # seen | unseen (held-out table/lighting styles)
styles: named               # named (the split's named styles) | random (domain-randomised, seen split only)
layout: mixed               # single | clutter | mixed
clutter_fraction: 0.5
clutter_objects: [4, 5]
min_challenging: 1          # transparent/reflective objects per clutter scene, at least
placement: drop             # drop | upright (MuJoCo settling)
procedural_fraction: 0.0    # P(an object comes from the training-only procedural families) instead of object_split's
height_scale: [1.0, 1.0]    # [lo, hi]: stretch every object vertically by U(lo, hi) before settling (taller shapes; 1,1: off)
settle_max_time: null       # s an attempt may take to come to rest; null: drop 5, upright 1 (some upright bottles rock longer)
views: 3
table_size: [0.6, 0.6]
camera:
  width: 320
  height: 240
  fov_y_deg: 50.0
  radius: [0.45, 0.6]
  elevation_deg: [35.0, 70.0]
  azimuth_span_deg: 120.0
  target_jitter: 0.02
render:
  spp: 32
  variant: auto             # llvm_ad_rgb where it runs (probed), else scalar_rgb; cuda_ad_rgb on a GPU machine
  max_depth: 10
grasps:
  n_samples: 300
  mu: 0.5
  n_rotations: 8
  opening_margin: 0.01
  max_approach_up_deg: 0.0  # approaches tilted up by more than this come through the table: not sampled (null: all)
  table_clearance: 0.003    # m: approaches drawn where the open hand clears the table top by this (null: the labeller of 2026-12-21)
  verify: true              # execute every collision-free grasp in MuJoCo (trial_outcome; false: -1, not executed)
  verify_max_per_object: null  # at most this many executed per object (spread evenly; others -1): a budget knob
  verify_trial:             # graspkit.sim.TrialConfig of the verification (any of its fields)
    shake: true
  keypoint_max_distance: 0.005
convex:
  method: vhacd
  max_parts: 8
  resolution: 20000
shard_index: 0
num_shards: 1
workers: 1
progress: true
verify: false          # resume: also check every file's sha256 of each finished scene (else sizes + manifest digest)

hydra:
  job:
    name: generate
    chdir: false
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}

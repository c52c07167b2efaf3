# graspkit evaluate: MonoGraspNet's experimental protocols in simulation (graspkit/eval/protocols/).
#   graspkit evaluate method=oracle                               # sanity upper bound, no model needed
#   graspkit evaluate method=depth_sensor protocol=single         # the Contact-GraspNet-role baseline
#   graspkit evaluate -m method=monograsp,monograsp_no_normals,depth_sensor,depth_mono \
#       models.monograsp=models/monograsp models.monograsp_no_normals=models/monograsp_no_normals \
#       models.depth_mono=models/mono_depth
#     -> multirun/evaluate/<date>/comparison.md (+ .csv, .png, .json): one column per method
#     (joblib runs the jobs in parallel, one per core; hydra.launcher.n_jobs=N to limit them)
#   ... hydra/launcher=submitit_slurm hydra.launcher.partition=<p>      # one Slurm job per method
# Models (null here; a null path stops the job with the command that makes it):
#   monograsp:            graspkit train output_dir=models/monograsp
#   monograsp_no_normals: graspkit train normal_source=none output_dir=models/monograsp_no_normals
#   depth_mono:           train_mono_depth(...) of graspkit.baselines.mono_depth (see the error message)
# The camera must match the training data's (graspkit generate's defaults below).
defaults:
  - method: monograsp       # monograsp | monograsp_no_normals | depth_sensor | depth_gt | depth_mono | oracle
  - override hydra/launcher: joblib
  - _self_

models:                     # method name -> model directory (fills a null checkpoint / model_dir)
  monograsp: null
  monograsp_no_normals: null
  depth_mono: null

protocol: both              # single | clutter | both
seed: 0

single:                     # success rate over positions x grasps_per_position (3 x 5 = 15) per object
  object_splits: [familiar, unfamiliar]
  style_splits: [seen, unseen]
  objects_per_family: 1
  families: null            # null: every family of each split
  materials: [normal, reflective, transparent]  # each shape in every listed material its family can take
                            #   (paired per-material rows); null: only the library's material per object
  positions: 3
  grasps_per_position: 5
  placement: upright        # upright (random yaw) | drop (random orientation, settled)
  select: top               # top: best-scored first | nearest: nearest the camera first

clutter:                    # completion rate = removed / initial objects, VGN/GIGA round rules
  sizes: [4, 5]
  scenes_per_size: 3
  object_split: familiar
  style_split: seen
  min_challenging: 1        # transparent / reflective objects per scene, at least
  placement: drop
  trials: 2                 # rounds per scene (the same objects, re-arranged)
  select: nearest           # the paper executes the grasp nearest the camera
  max_consecutive_failures: 2
  resettle_time: 2.0        # s the remaining objects get to come to rest after an attempt
  require_graspable: true   # drop the pile again while an object has no reachable grasp (oracle test)
  max_placements: 10        #   at most this many settlings; the last is kept, its ungraspable objects recorded
  avoid_failed: 0.0         # m: grasps this near one that failed since the last removal go last (0: off, VGN/GIGA)

analytic:                   # quality_score of every executed grasp, stored next to the physics outcome
  enabled: true
  opening: trial            # jaws start as the trial opens them (trial.open_margin); width: width + opening_margin
  mus: [1.2, 1.0, 0.8, 0.6, 0.4, 0.2]
  opening_margin: 0.01
  pad_rays: [3, 3]
  contact_tol: 0.003        # m: pad compliance (patch = rays within it of the first touch); 1e-5 = rigid pads

trial:                      # graspkit.sim.TrialConfig (any of its fields)
  shake: false
  lift_height: 0.1

camera:
  width: 320
  height: 240
  fov_y_deg: 50.0
  radius: [0.45, 0.6]
  elevation_deg: [35.0, 70.0]
  azimuth_span_deg: 120.0
  target_jitter: 0.02
render:
  spp: 16
  variant: auto             # llvm_ad_rgb where it runs (probed), else scalar_rgb
  max_depth: 10
convex:
  method: vhacd
  max_parts: 8
  resolution: 20000
table_size: [0.6, 0.6]

threads: 1                  # torch threads per job (jobs run in parallel under joblib)
output_dir: null            # null: the Hydra job directory
progress: true
rank_data: false            # true: write rank_data.npz (features + outcome of every executed single-object grasp; graspkit.pipeline.ranking)

hydra:
  job:
    name: evaluate
    chdir: false
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  callbacks:
    comparison:
      _target_: graspkit.eval.report.ComparisonCallback
      results_file: results.json
      name: comparison

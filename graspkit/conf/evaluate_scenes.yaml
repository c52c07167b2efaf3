# graspkit evaluate-scenes: analytic evaluation (collision + force closure, precision@k, AP) of a method
# on stored scenes -- generated or imported from real captures (graspkit import-bop), whose meshes and
# poses are known (graspkit/eval/stored.py).
#   graspkit evaluate-scenes data=data/ycbv_test method=oracle
#   graspkit evaluate-scenes data=data/ycbv_test method=monograsp models.monograsp=models/monograsp
defaults:
  - method: oracle          # any registered method (graspkit plugins)
  - _self_

models:                     # method name -> model directory (fills a null checkpoint / model_dir)
  monograsp: null
  monograsp_no_normals: null
  depth_mono: null
data: null                  # scenes root
top_k: 50
max_views: null             # null: every view
analytic:
  enabled: true
  mus: [1.2, 1.0, 0.8, 0.6, 0.4, 0.2]
  opening_margin: 0.01
  pad_rays: [3, 3]
  contact_tol: 0.003
threads: null
output_dir: null            # null: the Hydra job directory
progress: true

hydra:
  job:
    name: evaluate_scenes
    chdir: false
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}

# graspkit roundtrip: a sample grasp set through every registered codec.
#   graspkit roundtrip                                     # all codecs, bundled sample
#   graspkit roundtrip -m representations=selected representation=contact_graspnet,l2g,monograsp backend=numpy,torch
#   ... hydra/launcher=joblib   or   hydra/launcher=submitit_local (submitit_slurm on a cluster)
defaults:
  - representation: monograsp
  - _self_

representations: all      # all | selected (the `representation` group) | [name, ...]
sample: bundled           # bundled | random
n_grasps: 1000            # used when sample=random
seed: 0
backend: numpy            # numpy | torch
dtype: float64            # float32 | float64
angle_policy: clamp       # clamp | raise
output: roundtrip.json    # written into the Hydra job directory

hydra:
  job:
    name: roundtrip
    chdir: false
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}

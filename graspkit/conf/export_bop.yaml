# graspkit export-bop: graspkit scenes (generated or imported) -> a BOP dataset (bop_toolkit layout).
#   graspkit export-bop data/familiar_seen output_dir=data/bop_export split=test   (scenes_root=... also works)
# Resumable: BOP scene folders that exist are skipped.
scenes_root: null
output_dir: data/bop_export
split: test
depth_source: sensor        # sensor | gt: which depth goes to depth/
depth_scale: 0.1            # mm per uint16 unit
progress: true

hydra:
  job:
    name: export_bop
    chdir: false
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}

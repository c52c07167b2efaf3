# @package _global_
# preset=quick: a few epochs on a CPU in minutes. The components keep their light defaults
# (resnet18 detector / normal network / DWA backbone); crops are 48 px instead of 112.
crop:
  size: 48

train:
  detector:
    epochs: 4
    batch_size: 2
    lr: 1.0e-3
    optimizer: adam
    weight_decay: 0.0
    scheduler: none
    milestones: []
    grad_clip_norm: null
    warmup_steps: 0
  normals:
    epochs: 4
    batch_size: 2
    lr: 1.0e-3
    optimizer: adam
    weight_decay: 0.0
    scheduler: none
    milestones: []
    grad_clip_norm: null
    warmup_steps: 0
  dwa:
    epochs: 4
    batch_size: 32          # crops per optimizer step
    images_per_batch: 8
    lr: 1.0e-3
    optimizer: adam
    weight_decay: 0.0
    scheduler: none
    milestones: []
    grad_clip_norm: null
    warmup_steps: 0

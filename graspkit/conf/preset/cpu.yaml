# @package _global_
# preset=cpu: the recipe of the bundled models, sized for two CPU cores and about an hour of training
# (graspkit/assets/model/README.md). Use it with head=dense, the dense geometry head:
#   graspkit train preset=cpu head=dense normal_source=none ...
# Detector and dense head read the image at half resolution (conf/preset/components/cpu_*.yaml),
# photometric augmentation on, linear warm-up, Adam with a step decay.
data:
  heatmap_stride: 8

train:
  augment:
    brightness: 0.25
    contrast: 0.25
    saturation: 0.3
    noise_std: 0.01
  detector:
    epochs: 8
    batch_size: 8
    lr: 1.0e-3
    optimizer: adam
    weight_decay: 0.0
    scheduler: multistep
    milestones: [6]
    grad_clip_norm: 5.0
    warmup_steps: 50
  normals:
    epochs: 6
    batch_size: 8
    lr: 1.0e-3
    optimizer: adam
    weight_decay: 0.0
    scheduler: multistep
    milestones: [5]
    grad_clip_norm: 5.0
    warmup_steps: 50
  dwa:
    epochs: 8
    batch_size: 32
    images_per_batch: 8
    lr: 1.0e-3
    optimizer: adam
    weight_decay: 0.0
    scheduler: multistep
    milestones: [6]
    grad_clip_norm: 5.0
    warmup_steps: 50

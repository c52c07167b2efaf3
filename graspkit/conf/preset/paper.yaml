# @package _global_
# preset=paper: MonoGraspNet's networks and schedules (shared/REFERENCES.md).
#   Keypoint-Network: CenterNet heatmap branch on DLA-34 (HeatmapDetector.PAPER_OPTIONS); Adam, lr 1e-4,
#     batch 2, 30 epochs.
#   DWA-Network: Swin-B, patch size 2, on 112x112x6 crops; Adam, lr 1.25e-4, batch 32, 30 epochs,
#     lr / 10 at epochs 15 and 20.
#   Normal-Network: the paper gives no schedule; this uses Bae et al.'s public training defaults
#     (baegwangbin/surface_normal_uncertainty train.py: AdamW, lr 3.57e-4 with OneCycleLR (div 25,
#     final div 1e4), weight decay 0.01, batch 4, gradient clipping 0.1) for 30 epochs like the
#     other two networks (Bae et al. train 5 epochs on NYUv2, a much larger set).
#   Component options (conf/preset/components/paper_<slot>_<choice>.yaml) apply only to that choice:
#   DLA-34 for detector=heatmap, EfficientNet-B5 (Bae et al.'s encoder) for normal_source=learned; with
#   detector=oracle or normal_source=none nothing is added.
defaults:
  - override /backbone: swin_base_paper

crop:
  size: 112

train:
  detector:
    epochs: 30
    batch_size: 2
    lr: 1.0e-4
    optimizer: adam
    weight_decay: 0.0
    scheduler: none
    milestones: []
    grad_clip_norm: null
    warmup_steps: 0
  normals:
    epochs: 30
    batch_size: 4
    lr: 3.57e-4
    optimizer: adamw
    weight_decay: 0.01
    scheduler: onecycle
    div_factor: 25.0
    final_div_factor: 1.0e4
    milestones: []
    grad_clip_norm: 0.1
    warmup_steps: 0
  dwa:
    epochs: 30
    batch_size: 32
    images_per_batch: 8
    lr: 1.25e-4
    optimizer: adam
    weight_decay: 0.0
    scheduler: multistep
    milestones: [15, 20]
    gamma: 0.1
    grad_clip_norm: null
    warmup_steps: 0

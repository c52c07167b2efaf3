# preset=paper, detector=heatmap: HeatmapDetector.PAPER_OPTIONS (CenterNet's DLA-34, head width 256).
# Selected by conf/train.yaml's `optional preset/components@detector.options: ${preset}_detector_${detector}`.
backbone: dla34
head_channels: 256

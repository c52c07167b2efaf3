# preset=cpu, detector=heatmap: the network reads the image at half resolution (heatmap stride 8 px).
# nms_kernel 1: at stride 8 a 3x3 window is 24 px and a small object keeps one or two peaks; the best
# cells, adjacent ones included, fill the protocol's five grasps (README "Diagnosis ladder": +28 points).
backbone: resnet18
downsample: 2
nms_kernel: 1

# preset=cpu, detector=heatmap: the network reads the image at half resolution (heatmap stride 8 px).
backbone: resnet18
downsample: 2

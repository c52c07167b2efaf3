# preset=cpu, head=dense: the dense head reads the image at half resolution (maps at stride 8 px).
downsample: 2

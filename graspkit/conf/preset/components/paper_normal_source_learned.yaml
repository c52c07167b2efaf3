# preset=paper, normal_source=learned: Bae et al.'s encoder, EfficientNet-B5 (tf_efficientnet_b5_ap in their
# code, AdvProp ImageNet weights; graspkit builds the architecture, randomly initialised). Bae's decoder is
# replaced by LearnedNormalSource's U-Net decoder.
backbone: tf_efficientnet_b5

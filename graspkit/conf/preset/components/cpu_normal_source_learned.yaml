# preset=cpu, normal_source=learned: the bundled models' light encoder, object pixels weighted 4x.
backbone: mobilenetv3_small_100
object_weight: 4.0

"""The composed MonoGraspNet pipeline (see :mod:`graspkit.pipeline.pipeline`)."""

from graspkit.pipeline.pipeline import (
    CropConfig,
    GraspPipeline,
    PipelineConfig,
    Prediction,
    check_coverage,
    context_from_batch,
    provided_fields,
)

__all__ = [
    "CropConfig",
    "GraspPipeline",
    "PipelineConfig",
    "Prediction",
    "check_coverage",
    "context_from_batch",
    "provided_fields",
]

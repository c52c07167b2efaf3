"""Evaluation of grasp pipelines on held-out generated scenes.

* :mod:`graspkit.eval.metrics` — keypoint precision/recall, depth/width/angle errors of the head at
  ground-truth keypoints and normal errors, split by material class; ``evaluate_pipeline`` and a
  Markdown formatter.
* :mod:`graspkit.eval.quality` — analytic grasp quality: collision, finger contacts, force closure
  over a mu sweep, precision@k and AP.
* :mod:`graspkit.eval.methods` — the ``GraspMethod`` protocol and adapters (trained pipeline,
  depth baselines, oracle).
* :mod:`graspkit.eval.protocols` — the paper's single-object and clutter-removal protocols in
  MuJoCo, and the ``graspkit evaluate`` app.
* :mod:`graspkit.eval.report` — results tables, bar plots and the multirun comparison callback.

Names are imported lazily (``graspkit.eval.evaluate_pipeline`` loads :mod:`graspkit.eval.metrics`
on first use), so importing a sibling module of this package does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_METRICS_EXPORTS = (
    "CLASS_NAMES",
    "METRIC_HEADERS",
    "METRIC_NAMES",
    "KeypointCounts",
    "angle_error_deg",
    "depth_abs_rel",
    "evaluate_pipeline",
    "flatten_metrics",
    "format_metrics_table",
    "grouped_mean",
    "keypoint_detection_counts",
    "match_keypoints",
    "summarize_keypoint_counts",
    "vector_angle_deg",
    "width_error_mm",
)

__all__ = list(_METRICS_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _METRICS_EXPORTS:
        return getattr(importlib.import_module("graspkit.eval.metrics"), name)
    raise AttributeError(f"module 'graspkit.eval' has no attribute {name!r}")

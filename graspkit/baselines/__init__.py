"""Depth-based comparison baselines (MonoGraspNet's comparison rows, rebuilt without learned grasps).

* :mod:`graspkit.baselines.depth_grasps` -- :class:`DepthAntipodalDetector`, a geometric 6-DoF
  grasp detector on one depth image (the stand-in for depth-based Contact-GraspNet), and
  :class:`DepthGraspPipeline`, which runs it on sensor, ground-truth or predicted depth with the
  same ``predict(batch)`` output as :class:`graspkit.pipeline.GraspPipeline`;
* :mod:`graspkit.baselines.mono_depth` -- :class:`MonoDepthNet`, a monocular metric-depth network
  trained by graspkit on its own generated scenes (the stand-in for NeWCRFs); its depth feeds the
  detector ("monocular depth + grasp detector").

Layering: this package sits beside :mod:`graspkit.pipeline` (it imports the math core, the data
layer's friction-cone test and torch), and nothing below it imports it. The names below are
imported on first access, so ``import graspkit.baselines`` stays light and
``python -m graspkit.baselines.depth_grasps`` runs the module once.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "BaselineError": "depth_grasps",
    "DepthAntipodalDetector": "depth_grasps",
    "DepthGraspConfig": "depth_grasps",
    "DepthGraspPipeline": "depth_grasps",
    "DepthGraspStats": "depth_grasps",
    "DepthPrediction": "depth_grasps",
    "SupportPlane": "depth_grasps",
    "depth_to_cloud": "depth_grasps",
    "estimate_normals": "depth_grasps",
    "fit_support_plane": "depth_grasps",
    "gripper_collisions_with_points": "depth_grasps",
    "voxel_downsample": "depth_grasps",
    "MonoDepthConfig": "mono_depth",
    "MonoDepthNet": "mono_depth",
    "load_mono_depth": "mono_depth",
    "predict_depth": "mono_depth",
    "train_mono_depth": "mono_depth",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'graspkit.baselines' has no attribute {name!r}")
    return getattr(importlib.import_module(f"graspkit.baselines.{module}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))

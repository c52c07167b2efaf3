"""Depth-based comparison baselines (MonoGraspNet's comparison rows, rebuilt without learned grasps).

* :mod:`graspkit.baselines.depth_grasps` -- :class:`DepthAntipodalDetector`, a geometric 6-DoF
  grasp detector on one depth image (the stand-in for depth-based Contact-GraspNet), and
  :class:`DepthGraspPipeline`, which runs it on sensor, ground-truth or predicted depth with the
  same ``predict(batch)`` output as :class:`graspkit.pipeline.GraspPipeline`;
* :mod:`graspkit.baselines.mono_depth` -- :class:`MonoDepthNet`, a monocular metric-depth network
  trained by graspkit on its own generated scenes (the stand-in for NeWCRFs); its depth feeds the
  detector ("monocular depth + grasp detector").

Layering: this package sits beside :mod:`graspkit.pipeline` (it imports the math core, the data
layer's friction-cone test and torch), and nothing below it imports it.
"""

from __future__ import annotations

from graspkit.baselines.depth_grasps import (
    DepthAntipodalDetector,
    DepthGraspConfig,
    DepthGraspPipeline,
    DepthGraspStats,
    DepthPrediction,
    SupportPlane,
    depth_to_cloud,
    estimate_normals,
    fit_support_plane,
    gripper_collisions_with_points,
    voxel_downsample,
)

__all__ = [
    "DepthAntipodalDetector",
    "DepthGraspConfig",
    "DepthGraspPipeline",
    "DepthGraspStats",
    "DepthPrediction",
    "SupportPlane",
    "depth_to_cloud",
    "estimate_normals",
    "fit_support_plane",
    "gripper_collisions_with_points",
    "voxel_downsample",
]

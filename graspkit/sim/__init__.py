"""Physics simulation with MuJoCo: convex decomposition, scene building, settling objects on a table.

World frame = base frame (z up, metres, table top at ``z = 0``); MuJoCo quaternions are
``(w, x, y, z)``, graspkit's own convention (:func:`graspkit.core.se3.rotmat_to_quat_wxyz`).
See :mod:`graspkit.sim.mjcf` and :mod:`graspkit.sim.settle` for the details.
"""

from graspkit.sim.convex import clear_convex_cache, convex_parts
from graspkit.sim.errors import MeshError, PlacementError, SettleError, SimParameterError
from graspkit.sim.grasp_trial import (
    GraspTrialSim,
    SceneObject,
    TrialBatch,
    TrialConfig,
    TrialOutcome,
    TrialResult,
    run_grasp_trial,
    run_trials,
)
from graspkit.sim.mjcf import (
    SceneBuilder,
    body_poses,
    free_body_velocities,
    set_free_body_poses,
)
from graspkit.sim.settle import RestReport, SettleResult, settle_objects, settle_scene, simulate_until_rest
from graspkit.sim.verify import VERIFY_TRIAL, outcome_codes, verify_grasps

__all__ = [
    "VERIFY_TRIAL",
    "GraspTrialSim",
    "MeshError",
    "PlacementError",
    "RestReport",
    "SceneBuilder",
    "SceneObject",
    "SettleError",
    "SettleResult",
    "SimParameterError",
    "TrialBatch",
    "TrialConfig",
    "TrialOutcome",
    "TrialResult",
    "body_poses",
    "clear_convex_cache",
    "convex_parts",
    "free_body_velocities",
    "outcome_codes",
    "run_grasp_trial",
    "run_trials",
    "set_free_body_poses",
    "settle_objects",
    "settle_scene",
    "simulate_until_rest",
    "verify_grasps",
]

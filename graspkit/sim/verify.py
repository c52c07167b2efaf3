"""Physics verification of grasp labels: each grasp executed on its object alone (as ACRONYM does).

:func:`verify_grasps` runs the floating-hand trial of :mod:`graspkit.sim.grasp_trial` (pre-grasp,
approach, close, lift and, by default, shake) once per grasp on one object resting on the table at
its scene pose, and returns one outcome code per grasp: the index of the
:class:`~graspkit.sim.grasp_trial.TrialOutcome` in its declaration order (``0`` = success, the same
codes as the scene format's ``trial_outcome``, :data:`graspkit.data.format.TRIAL_OUTCOMES`).

Why the object alone: the scene's collision check already rejects grasps that hit the table or a
neighbour; what physics adds is whether the object is *held* (mass, friction, contact geometry), a
property of the object and the grasp. An object resting on another one is not supported when
alone: it falls before the hand arrives, so its grasps are labelled failures (conservative: no
wrong "success").

Determinism: each trial has its own seed (shake axes, pose noise) and starts from
``mj_resetData``, so the codes are a function of (object, pose, grasps, config, seed) only.

Units: metres, kilograms; poses ``(4, 4)`` ``T_world_from_x`` in the base frame (z up, table top
``z = 0``).

Speed: ``python benchmarks/label_verification.py`` prints verified grasps per second.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import trimesh

from graspkit.core.arrays import Array, to_numpy
from graspkit.core.gripper import ParallelJawGripper
from graspkit.sim.grasp_trial import GraspTrialSim, SceneObject, TrialConfig, TrialOutcome
from graspkit.sim.mjcf import DEFAULT_FRICTION, Friction

__all__ = ["OUTCOME_CODES", "VERIFY_TRIAL", "outcome_codes", "verify_grasps"]

OUTCOME_CODES: dict[TrialOutcome, int] = {o: k for k, o in enumerate(TrialOutcome)}
""":class:`TrialOutcome` -> its int8 code (declaration order; ``SUCCESS`` = 0)."""

VERIFY_TRIAL = TrialConfig(shake=True)
"""The default trial of label verification: the evaluation's trial plus two shake cycles."""


def outcome_codes(outcomes: Sequence[TrialOutcome]) -> np.ndarray:
    """``(N,)`` int8 codes (:data:`OUTCOME_CODES`) of trial outcomes."""
    return np.array([OUTCOME_CODES[o] for o in outcomes], dtype=np.int8)


def verify_grasps(
    mesh: trimesh.Trimesh,
    T_world_from_obj: Array,
    grasp_poses: Array,
    widths: Array,
    *,
    parts: Sequence[trimesh.Trimesh] | None = None,
    mass: float | None = None,
    friction: Friction = DEFAULT_FRICTION,
    config: TrialConfig | None = None,
    seeds: int | Sequence[int] = 0,
    gripper: ParallelJawGripper | None = None,
    table_size: Sequence[float] | None = None,
    workers: int = 1,
    **overrides: Any,
) -> np.ndarray:
    """Execute every grasp on ``mesh`` alone on the table; one outcome code per grasp.

    Args:
        mesh: closed object mesh in its object frame (metres).
        T_world_from_obj: ``(4, 4)`` object pose (resting on the table, top ``z = 0``).
        grasp_poses: ``(N, 4, 4)`` ``T_world_from_grasp`` (canonical gripper frame).
        widths: ``(N,)`` contact-to-contact widths (m), in ``[0, max_width]``.
        parts: convex parts in the object frame (default :func:`graspkit.sim.convex_parts`).
        mass: kg (default the simulator's density x parts volume); friction: the object's
            (and the pads') friction, see :class:`graspkit.sim.grasp_trial.SceneObject`.
        config: the trial (default :data:`VERIFY_TRIAL`); ``overrides`` replace its fields.
        seeds: per-grasp trial seeds ``(N,)``, or an int ``s`` meaning ``s, s + 1, ..., s + N - 1``.
        gripper, table_size, workers: as in :func:`graspkit.sim.run_trials`.

    Returns:
        ``(N,)`` int8 outcome codes (:data:`OUTCOME_CODES`), ``0`` = held after lift (and shake).

    Raises:
        ShapeError, NonFiniteError, NotARotationError, WidthError: bad poses or widths.
        MeshError, SimParameterError: a bad object or trial parameter.
    """
    poses = np.asarray(to_numpy(grasp_poses), dtype=np.float64)
    if poses.ndim == 3 and poses.shape[0] == 0:
        return np.zeros(0, dtype=np.int8)
    sim = GraspTrialSim(
        [SceneObject(mesh, np.asarray(to_numpy(T_world_from_obj), dtype=np.float64), mass=mass,
                     friction=friction, parts=parts)],
        gripper=gripper,
        config=VERIFY_TRIAL if config is None else config,
        table_size=table_size,
        **overrides,
    )  # fmt: skip
    n = poses.shape[0] if poses.ndim == 3 else 1
    batch = sim.run_batch(poses, widths, seeds=seeds, targets=[0] * n, workers=workers)
    return outcome_codes(batch.outcomes)

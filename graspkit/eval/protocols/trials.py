"""Executing a method's grasps: their order (:func:`grasp_order`; :func:`avoid_failed_order`, the
clutter robot's memory of its failed grasps), the MuJoCo trials with the analytic check of each
(:func:`execute_grasps`), re-settling the objects after an attempt and telling which fell off the
table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from graspkit.core import se3
from graspkit.core.errors import ConfigError, FrameError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.eval.protocols.config import _FELL_OFF_DEPTH
from graspkit.eval.protocols.scenes import SceneSetup

MISSING = "missing"
"""Outcome of a trial the method gave no grasp for (counted as a failure)."""


def _analytic(setup: SceneSetup, objects: Sequence[Any], grasps: GraspSet) -> list[dict[str, Any]]:
    from graspkit.eval.quality import quality_score
    from graspkit.sim.grasp_trial import trial_opening

    a = setup.analytic
    # "width": quality_score's own min(width + opening_margin, max_width)
    opening = trial_opening(setup.trial, grasps.widths, setup.gripper.max_width) if a.opening == "trial" else None
    q = quality_score(
        grasps,
        [(o.mesh, o.T_world_from_obj) for o in objects],
        setup.gripper,
        obstacles=[(setup.table_mesh, np.eye(4))],
        opening=opening,
        mus=a.mus,
        opening_margin=a.opening_margin,
        pad_rays=a.pad_rays,
        contact_tol=a.contact_tol,
    )
    out = []
    for i in range(len(q)):
        on = int(q.contacts.object_index[i, 0]) if not q.rejected[i] else None
        mu = float(q.mu_min[i])
        out.append({"mu_min": mu if math.isfinite(mu) else None, "quality": float(q.quality[i]),
                    "collision": bool(q.collision[i]), "rejected": bool(q.rejected[i]),
                    "force_closure": math.isfinite(mu), "object": on})  # fmt: skip
    return out


def grasp_order(grasps: GraspSet, select: str, T_base_from_cam: np.ndarray, gripper: ParallelJawGripper) -> np.ndarray:
    """Indices of ``grasps`` in execution order: ``top`` keeps the method's order (best first);
    ``nearest`` sorts by the distance of the grasp centre to the camera centre (stable)."""
    if select == "top" or len(grasps) == 0:
        return np.arange(len(grasps))
    if select != "nearest":
        raise ConfigError(f"select: expected 'top' or 'nearest', got {select!r}")
    d = np.linalg.norm(np.asarray(grasps.centers(gripper)) - np.asarray(T_base_from_cam)[:3, 3], axis=-1)
    return np.argsort(d, kind="stable")


def avoid_failed_order(
    order: np.ndarray, centres: np.ndarray, failed: np.ndarray, radius: float
) -> tuple[np.ndarray, int]:
    """``order`` (indices into ``centres (N, 3)``, m) with the grasps whose centre lies within
    ``radius`` (m, inclusive) of any of ``failed (F, 3)`` (centres of grasps that failed) moved to
    the end; both parts keep their order (a stable partition). ``radius = 0`` or no failures: ``order``
    unchanged. Vectorised: one ``(N, F)`` distance matrix.

    Returns:
        ``(order, n_near)``: the new order and how many of its grasps were moved back.

    Raises:
        ConfigError: ``radius < 0`` or arrays of the wrong shape.
    """
    order = np.asarray(order, dtype=np.int64)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    failed = np.asarray(failed, dtype=np.float64).reshape(-1, 3)
    if radius < 0:
        raise ConfigError(f"avoid_failed: must be >= 0 m, got {radius}")
    if order.ndim != 1 or (len(order) and (order.min() < 0 or order.max() >= len(centres))):
        raise ConfigError(f"avoid_failed_order: order must index the {len(centres)} centres, got {order.tolist()}")
    if radius == 0 or len(failed) == 0 or len(order) == 0:
        return order, 0
    d = np.linalg.norm(centres[order][:, None, :] - failed[None, :, :], axis=-1)
    near = (d <= radius).any(axis=1)
    return np.concatenate([order[~near], order[near]]), int(near.sum())


def execute_grasps(
    setup: SceneSetup,
    objects: Sequence[Any],
    grasps: GraspSet,
    n_trials: int,
    *,
    order: np.ndarray | None = None,
    seeds: Sequence[int] | int = 0,
) -> tuple[list[dict[str, Any]], Any]:
    """Execute ``n_trials`` grasps of ``grasps`` (base frame) on ``objects`` in MuJoCo.

    Grasp ``order[k]`` is trial ``k`` (default the given order); every trial starts from the same
    initial scene. When fewer than ``n_trials`` grasps exist, the missing trials are records with
    outcome :data:`MISSING` and ``success = False`` — never fewer trials.

    Returns:
        ``(records, batch)``: one JSON-able dict per trial (``trial``, ``rank`` = index in the
        method's list or None, ``score``, ``width``, ``pose`` (4x4 list), ``outcome``, ``success``,
        ``detail``, ``target``, ``target_name``, ``seed``, ``analytic`` (None when disabled or
        missing)); and the :class:`graspkit.sim.TrialBatch` (None when nothing ran).

    Raises:
        FrameError: ``grasps`` are not in the base frame. ConfigError: ``n_trials < 1`` or a seed
        count that is not ``n_trials``.
    """
    from graspkit.sim import GraspTrialSim, SceneObject

    if grasps.frame != "base":
        raise FrameError(f"execute_grasps: grasps must be in the base frame, got frame {grasps.frame!r}")
    if n_trials < 1:
        raise ConfigError(f"n_trials: expected >= 1, got {n_trials}")
    order = np.arange(len(grasps)) if order is None else np.asarray(order, dtype=np.int64)
    chosen = order[:n_trials]
    seed_list = [int(seeds) + k for k in range(n_trials)] if isinstance(seeds, (int, np.integer)) else list(seeds)
    if len(seed_list) != n_trials:
        raise ConfigError(f"seeds: expected {n_trials}, got {len(seed_list)}")
    records: list[dict[str, Any]] = []
    batch = None
    if len(chosen):
        g = grasps.numpy().subset(chosen)
        sim = GraspTrialSim(
            [SceneObject(o.mesh, o.T_world_from_obj, mass=_mass(o), parts=setup.parts(o)) for o in objects],
            gripper=setup.gripper,
            config=setup.trial,
            table_size=setup.table.size_xy,
        )
        batch = sim.run_batch(g.poses, g.widths, seeds=seed_list[: len(chosen)])
        checks = _analytic(setup, objects, g) if setup.analytic.enabled else [None] * len(chosen)
        for k, (r, check) in enumerate(zip(batch.results, checks, strict=True)):
            records.append({
                "trial": k, "rank": int(chosen[k]),
                "score": None if g.scores is None else float(g.scores[k]),
                "width": float(g.widths[k]), "pose": np.asarray(g.poses[k]).tolist(),
                "outcome": r.outcome.value, "success": bool(r.success), "detail": r.detail,
                "target": int(r.target), "target_name": objects[r.target].name, "seed": seed_list[k],
                "analytic": check,
            })  # fmt: skip
    for k in range(len(chosen), n_trials):
        records.append({
            "trial": k, "rank": None, "score": None, "width": None, "pose": None, "outcome": MISSING,
            "success": False, "detail": f"the method returned {len(grasps)} grasp(s); trial {k + 1} of {n_trials} "
            "has none and counts as a failure", "target": None, "target_name": None, "seed": seed_list[k],
            "analytic": None,
        })  # fmt: skip
    return records, batch


def _mass(obj: Any) -> float | None:
    """The object's mass (kg, :func:`graspkit.data.objects.physical_properties`), or ``None`` (the
    simulator's default density) for an object without a library model."""
    from graspkit.data.objects import physical_properties

    model = getattr(obj, "model", None)
    return None if model is None else physical_properties(model).mass


def _resettle(setup: SceneSetup, objects: Sequence[Any], poses: np.ndarray, max_time: float) -> tuple[np.ndarray, str]:
    """Let ``objects`` at ``poses`` come to rest on the table (no hand); returns the poses and ``""``
    or why they are not at rest."""
    import mujoco

    from graspkit.sim import SceneBuilder, body_poses, simulate_until_rest

    b = SceneBuilder(timestep=setup.trial.timestep)
    b.add_table(setup.table.size_xy)
    names = [b.add_free_body(f"obj{i}", setup.parts(o), poses[i], mass=_mass(o)) for i, o in enumerate(objects)]
    model = b.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    report = simulate_until_rest(model, data, names, max_time=max_time)
    return body_poses(model, data, names), report.reason


def _fell_off(setup: SceneSetup, obj: Any, T: np.ndarray) -> bool:
    """Below the table top (lowest vertex < -2 cm) or centre beyond the table's edge."""
    v = se3.transform_points(T, np.asarray(obj.mesh.vertices))
    half = np.asarray(setup.table.size_xy) / 2.0
    return bool(v[:, 2].max() < -_FELL_OFF_DEPTH or np.any(np.abs(T[:2, 3]) > half))

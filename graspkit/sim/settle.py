"""Place objects on a table by physics settling in MuJoCo.

Conventions:
    * World frame = base frame: z up, metres; the table top is the plane ``z = 0``, a
      ``table_size[0] x table_size[1]`` rectangle centred on the origin.
    * Every object is given as a ``trimesh.Trimesh`` in its own frame; a result pose is
      ``T_world_from_obj`` (``(4, 4)`` float64), so ``transform_points(T, mesh.vertices)`` puts the
      mesh where it came to rest. For ``mode="upright"`` the object frame is assumed to be one in
      which the object stands upright with identity orientation (as the object library writes
      them); the lowest vertex need not be exactly at ``z = 0``, it is measured.
    * Collision shapes are convex parts (:func:`graspkit.sim.convex.convex_parts`), so concave
      objects keep their cavities.

Failure policy (nothing is dropped silently): an *attempt* fails if any object falls off the
table (its whole bounding sphere goes below the table top), does not come to rest within
``max_time``, ends with its lowest vertex below ``-on_table_tol``, or the simulation goes
unstable. A failed attempt is retried with a fresh random layout drawn from the same ``rng``, up
to ``max_attempts`` attempts in all; then :class:`graspkit.sim.errors.SettleError` is raised with
every attempt's reason. The retries keep the call deterministic for a given seed.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import mujoco
import numpy as np
import trimesh

from graspkit.core.checks import check_finite
from graspkit.core.errors import ShapeError
from graspkit.core.se3 import random_rotmat
from graspkit.sim.convex import check_mesh, convex_parts
from graspkit.sim.errors import MeshError, PlacementError, SettleError, SimParameterError
from graspkit.sim.mjcf import (
    DEFAULT_FRICTION,
    Friction,
    SceneBuilder,
    _free_qpos_addresses,
    _size2,
    body_poses,
    friction_triple,
    positive_float,
    set_free_body_poses,
)

log = logging.getLogger(__name__)

SettleMode = Literal["drop", "upright"]

_DEFAULT_MAX_TIME = {"drop": 5.0, "upright": 1.0}
_LAYOUT_GAP = 0.002
"""Extra clearance (m) between bounding spheres / footprint circles of the initial layout."""
_UPRIGHT_CLEARANCE = 0.0005
"""Height (m) of the lowest vertex above the table when an upright object is released."""
_FALL_MARGIN = 0.01
"""An object counts as fallen off once its bounding sphere's top is this far below z = 0."""


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class RestReport:
    """Outcome of :func:`simulate_until_rest`.

    Attributes:
        at_rest: every watched body stayed below the velocity thresholds for ``rest_time``.
        time: simulated seconds at the end.
        reason: ``""`` when at rest, otherwise why not (timeout, abort message, instability).
    """

    at_rest: bool
    time: float
    reason: str = ""


@dataclass(frozen=True)
class SettleResult:
    """Outcome of :func:`settle_scene`.

    Attributes:
        poses: ``(N, 4, 4)`` float64 ``T_world_from_obj``, in input order.
        sim_time: simulated seconds of the successful attempt.
        attempts: attempts used (1 = first layout settled).
        wall_time: wall-clock seconds of the whole call (decomposition, compile, all attempts).
        failures: reason of each failed attempt, in order.
    """

    poses: np.ndarray
    sim_time: float
    attempts: int
    wall_time: float
    failures: tuple[str, ...] = field(default=())


# ----------------------------------------------------------------------------- simulation


def simulate_until_rest(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    names: Sequence[str],
    *,
    max_time: float,
    rest_lin_vel: float = 0.005,
    rest_ang_vel: float = 0.05,
    rest_time: float = 0.1,
    check_every: float = 0.02,
    abort: Callable[[mujoco.MjModel, mujoco.MjData], str | None] | None = None,
) -> RestReport:
    """Step ``data`` until the free bodies ``names`` are at rest, or ``max_time`` (simulated
    seconds, counted from ``data.time`` on entry) has passed.

    At rest means: at every check (each ``check_every`` s) for ``rest_time`` s in a row, every
    body's linear speed is below ``rest_lin_vel`` (m/s) and its angular speed below
    ``rest_ang_vel`` (rad/s). A body released in the air does not count as at rest: gravity
    changes its speed by ``9.81 * check_every`` m/s between checks.

    Args:
        abort: optional ``abort(model, data) -> reason | None`` called at every check; a
            non-``None`` reason stops the simulation early (e.g. an object fell off the table).

    Returns:
        :class:`RestReport`. An unstable simulation (MuJoCo's bad-acceleration warning or
        non-finite state) is reported as not at rest.
    """
    max_time = positive_float(max_time, "max_time")
    check_every = positive_float(check_every, "check_every")
    rest_time = positive_float(rest_time, "rest_time", allow_zero=True)
    lin_tol = positive_float(rest_lin_vel, "rest_lin_vel")
    ang_tol = positive_float(rest_ang_vel, "rest_ang_vel")
    dof = _free_qpos_addresses(model, names)[:, 1]
    dof_idx = dof[:, None] + np.arange(6)
    nstep = max(1, round(check_every / model.opt.timestep))
    need = max(1, int(np.ceil(rest_time / (nstep * model.opt.timestep) - 1e-9)))
    t_end = data.time + max_time
    bad0 = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
    calm = 0
    while data.time < t_end - 1e-12:
        mujoco.mj_step(model, data, nstep=nstep)
        if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > bad0 or not np.all(np.isfinite(data.qpos)):
            return RestReport(False, float(data.time), "simulation went unstable (MuJoCo bad acceleration)")
        if abort is not None:
            reason = abort(model, data)
            if reason is not None:
                return RestReport(False, float(data.time), reason)
        v = data.qvel[dof_idx]
        still = np.all(np.linalg.norm(v[:, :3], axis=1) < lin_tol) and np.all(
            np.linalg.norm(v[:, 3:], axis=1) < ang_tol
        )
        calm = calm + 1 if still else 0
        if calm >= need:
            return RestReport(True, float(data.time))
    v = data.qvel[dof_idx]
    moving = np.flatnonzero(
        (np.linalg.norm(v[:, :3], axis=1) >= lin_tol) | (np.linalg.norm(v[:, 3:], axis=1) >= ang_tol)
    )
    if moving.size:
        why = "moving: " + ", ".join(names[i] for i in moving)
    else:
        why = f"still only for the last {calm * nstep * model.opt.timestep:.3g} s of the {rest_time:g} s required"
    return RestReport(False, float(data.time), f"not at rest after {max_time:g} s ({why})")


# ----------------------------------------------------------------------------- layouts


@dataclass(frozen=True)
class _Shape:
    hull_vertices: np.ndarray  # (V, 3) object frame
    centre: np.ndarray  # (3,) bounding-box centre, object frame
    radius: float  # bounding sphere radius about centre
    centre_xy_radius: float  # footprint circle radius about centre[:2] (yaw invariant)
    min_z: float  # lowest vertex z at identity orientation


def _shape_of(mesh: trimesh.Trimesh) -> _Shape:
    v = np.asarray(mesh.convex_hull.vertices, dtype=np.float64)
    c = 0.5 * (v.min(0) + v.max(0))
    return _Shape(
        hull_vertices=v,
        centre=c,
        radius=float(np.linalg.norm(v - c, axis=1).max()),
        centre_xy_radius=float(np.linalg.norm(v[:, :2] - c[:2], axis=1).max()),
        min_z=float(v[:, 2].min()),
    )


def _drop_layout(
    shapes: Sequence[_Shape], region: np.ndarray, drop_height: float, rng: np.random.Generator, *, tries: int = 32
) -> np.ndarray:
    """Random orientations; bounding-sphere centres in ``region`` in xy, stacked in z so that no
    two spheres (plus a gap) intersect and every sphere bottom is >= ``drop_height``.

    Each object draws ``tries`` uniform xy candidates and takes the one that lets it start
    lowest (the first such, for determinism): objects spread out over the region and are only
    stacked where they do not fit side by side, which keeps drop heights — and rolling — low.
    """
    n = len(shapes)
    R = random_rotmat(n, rng)
    r = np.array([s.radius for s in shapes])
    xy = np.zeros((n, 2))
    z = np.zeros(n)
    for i in range(n):  # greedy: each sphere goes just above every earlier sphere it would hit
        cand = rng.uniform(region[0], region[1], size=(tries, 2))
        zc = np.full(tries, drop_height + r[i])
        if i:
            reach = r[i] + r[:i] + _LAYOUT_GAP  # (i,)
            d = np.linalg.norm(cand[:, None, :] - xy[None, :i], axis=2)  # (tries, i)
            lift = np.where(d < reach, z[:i] + np.sqrt(np.clip(reach**2 - d**2, 0.0, None)), -np.inf)
            zc = np.maximum(zc, lift.max(axis=1))
        k = int(np.argmin(zc))
        xy[i], z[i] = cand[k], zc[k]
    centres = np.concatenate([xy, z[:, None]], axis=1)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = centres - np.einsum("nij,nj->ni", R, np.stack([s.centre for s in shapes]))
    return T


def _upright_layout(
    shapes: Sequence[_Shape], region: np.ndarray, rng: np.random.Generator, *, tries: int = 200, restarts: int = 20
) -> np.ndarray:
    """Random yaw; footprint-circle centres uniform in ``region`` with no two circles (plus a
    gap) overlapping (rejection sampling); lowest vertex ``_UPRIGHT_CLEARANCE`` above z = 0."""
    n = len(shapes)
    r = np.array([s.centre_xy_radius for s in shapes])
    for _ in range(restarts):
        xy = np.zeros((n, 2))
        ok = True
        for i in range(n):
            cand = rng.uniform(region[0], region[1], size=(tries, 2))
            if i:
                d = np.linalg.norm(cand[:, None, :] - xy[None, :i], axis=2)
                free = np.all(d >= r[i] + r[:i] + _LAYOUT_GAP, axis=1)
            else:
                free = np.ones(tries, dtype=bool)
            if not free.any():
                ok = False
                break
            xy[i] = cand[np.argmax(free)]
        if ok:
            break
    else:
        raise PlacementError(
            f"upright layout: could not place {n} objects with footprint radii {np.round(r, 4).tolist()} m "
            f"without overlap in region {region.tolist()} ({restarts} restarts x {tries} tries per object); "
            "enlarge the region or use fewer objects"
        )
    yaw = rng.uniform(0.0, 2.0 * np.pi, size=n)
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    local = np.stack([sh.centre for sh in shapes])
    T[:, :2, 3] = xy - np.einsum("nij,nj->ni", T[:, :2, :2], local[:, :2])
    T[:, 2, 3] = _UPRIGHT_CLEARANCE - np.array([sh.min_z for sh in shapes])
    return T


# ----------------------------------------------------------------------------- public API


def settle_scene(
    meshes: Sequence[trimesh.Trimesh],
    rng: np.random.Generator | int,
    *,
    mode: SettleMode = "drop",
    table_size: Sequence[float] = (0.6, 0.6),
    region: np.ndarray | Sequence[Sequence[float]] | None = None,
    drop_height: float = 0.05,
    max_time: float | None = None,
    masses: Sequence[float] | None = None,
    density: float = 500.0,
    friction: Friction = DEFAULT_FRICTION,
    parts: Sequence[Sequence[trimesh.Trimesh]] | None = None,
    max_attempts: int = 5,
    timestep: float = 0.002,
    rest_lin_vel: float = 0.005,
    rest_ang_vel: float = 0.05,
    on_table_tol: float = 0.005,
) -> SettleResult:
    """Like :func:`settle_objects`, returning a :class:`SettleResult` with timings and retries."""
    t0 = time.perf_counter()
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        rng = np.random.default_rng(int(rng))
    if not isinstance(rng, np.random.Generator):
        raise SimParameterError(f"rng: expected a numpy.random.Generator or an int seed, got {type(rng).__name__}")
    if mode not in ("drop", "upright"):
        raise SimParameterError(f"mode: expected 'drop' or 'upright', got {mode!r}")
    meshes = list(meshes) if not isinstance(meshes, trimesh.Trimesh) else [meshes]
    if not meshes:
        raise MeshError("meshes: expected at least one mesh, got none")
    for i, m in enumerate(meshes):
        check_mesh(m, f"meshes[{i}]")
    n = len(meshes)
    sx, sy = _size2(table_size, "table_size")
    region_arr = _region(region, sx, sy)
    drop_height = positive_float(drop_height, "drop_height", allow_zero=True)
    max_time = _DEFAULT_MAX_TIME[mode] if max_time is None else positive_float(max_time, "max_time")
    fr = friction_triple(friction)
    if isinstance(max_attempts, bool) or not isinstance(max_attempts, (int, np.integer)) or max_attempts < 1:
        raise SimParameterError(f"max_attempts: expected an integer >= 1, got {max_attempts!r}")
    on_table_tol = positive_float(on_table_tol, "on_table_tol", allow_zero=True)
    mass = _masses(meshes, masses, density)
    if parts is None:
        parts = [convex_parts(m) for m in meshes]
    else:
        parts = [list(p) for p in parts]
        if len(parts) != n:
            raise ShapeError(f"parts: has {len(parts)} entries but meshes has {n}")

    builder = SceneBuilder(timestep=timestep)
    builder.add_table((sx, sy), friction=fr)
    names = [builder.add_free_body(f"obj{i}", parts[i], mass=mass[i], friction=fr) for i in range(n)]
    model = builder.compile()
    data = mujoco.MjData(model)
    shapes = [_shape_of(m) for m in meshes]
    centres = np.stack([s.centre for s in shapes])
    radii = np.array([s.radius for s in shapes])

    def fell_off(model: mujoco.MjModel, data: mujoco.MjData) -> str | None:
        T = body_poses(model, data, names)
        top = np.einsum("nij,nj->ni", T[:, :3, :3], centres)[:, 2] + T[:, 2, 3] + radii
        gone = np.flatnonzero(top < -_FALL_MARGIN)
        return f"fell off the table: {', '.join(names[i] for i in gone)}" if gone.size else None

    failures: list[str] = []
    for attempt in range(1, int(max_attempts) + 1):
        if mode == "drop":
            T0 = _drop_layout(shapes, region_arr, drop_height, rng)
        else:
            T0 = _upright_layout(shapes, region_arr, rng)
        mujoco.mj_resetData(model, data)
        set_free_body_poses(model, data, names, T0)
        report = simulate_until_rest(
            model, data, names, max_time=max_time, rest_lin_vel=rest_lin_vel, rest_ang_vel=rest_ang_vel, abort=fell_off
        )
        reason = report.reason
        if report.at_rest:
            T = body_poses(model, data, names)
            low = np.array([(sh.hull_vertices @ Ti[:3, :3].T + Ti[:3, 3])[:, 2].min() for sh, Ti in zip(shapes, T)])
            below = np.flatnonzero(low < -on_table_tol)
            if not below.size:
                log.debug("settled %d objects in %.3f s simulated, attempt %d", n, report.time, attempt)
                return SettleResult(T, report.time, attempt, time.perf_counter() - t0, tuple(failures))
            reason = "came to rest below the table top: " + ", ".join(
                f"{names[i]} (lowest z {low[i]:.4f} m)" for i in below
            )
        failures.append(f"attempt {attempt}: {reason}")
        log.debug("settle attempt %d failed: %s", attempt, reason)
    raise SettleError(f"{n} objects did not settle on the table in {max_attempts} attempts: " + "; ".join(failures))


def settle_objects(
    meshes: Sequence[trimesh.Trimesh],
    rng: np.random.Generator | int,
    *,
    mode: SettleMode = "drop",
    table_size: Sequence[float] = (0.6, 0.6),
    region: np.ndarray | Sequence[Sequence[float]] | None = None,
    drop_height: float = 0.05,
    max_time: float | None = None,
    masses: Sequence[float] | None = None,
    density: float = 500.0,
    friction: Friction = DEFAULT_FRICTION,
    parts: Sequence[Sequence[trimesh.Trimesh]] | None = None,
    max_attempts: int = 5,
    timestep: float = 0.002,
    rest_lin_vel: float = 0.005,
    rest_ang_vel: float = 0.05,
    on_table_tol: float = 0.005,
) -> list[np.ndarray]:
    """Settle ``meshes`` on a table by simulation and return where they came to rest.

    Modes:
        * ``"drop"``: uniformly random orientations (:func:`graspkit.core.se3.random_rotmat`);
          bounding-sphere centres in ``region`` in xy (the lowest-starting of 32 uniform candidates
          per object, so objects spread out before they stack) and stacked in z so that no two
          spheres overlap and each sphere's bottom is at least ``drop_height`` above the table;
          released at rest and simulated until at rest or ``max_time`` (default 5 s).
        * ``"upright"``: each object at identity orientation turned by a uniform random yaw
          about +z, footprint circles placed without overlap in ``region`` (rejection sampling),
          lowest vertex 0.5 mm above the table; then a short settle (default ``max_time`` 1 s).

    Args:
        meshes: ``N >= 1`` object meshes in their own frames (metres); a single
            ``trimesh.Trimesh`` is taken as ``[mesh]``.
        rng: ``numpy.random.Generator`` or int seed; the only source of randomness, so equal
            seeds give equal poses (MuJoCo is deterministic on a given machine and build).
        table_size: ``(sx, sy)`` metres of the table top, centred on the origin.
        region: ``(2, 2)`` ``[[x_min, y_min], [x_max, y_max]]`` (metres, world frame) in which the
            sphere / footprint centres are sampled; must lie on the table top. Default: the
            central half of the table, ``[[-sx/4, -sy/4], [sx/4, sy/4]]``.
        drop_height: metres between the table top and the lowest point of the lowest bounding
            sphere in ``"drop"`` mode (``>= 0``).
        max_time: simulated seconds per attempt (> 0); default by mode, see above.
        masses: ``(N,)`` kg per object. Default: ``density`` x mesh volume (the convex hull's
            volume if the mesh is not watertight).
        density: kg/m³, used when ``masses`` is ``None``.
        friction: sliding coefficient, or ``(sliding, torsional, rolling)``; for objects and table.
        parts: optional precomputed convex parts per object (e.g. :func:`convex_parts` with
            custom options); default ``convex_parts(mesh)`` (V-HACD, cached).
        max_attempts: layouts tried before giving up (>= 1); see the module's failure policy.
            Round objects (cups on their side, capsules) sometimes roll off: with the defaults,
            1 of 21 attempts failed for 5 objects dropped with seeds 0-19.
        timestep: MuJoCo step (s).
        rest_lin_vel, rest_ang_vel: at-rest thresholds (m/s, rad/s) held for 0.1 s.
        on_table_tol: metres an object's lowest vertex may lie below ``z = 0`` (soft contact
            penetration) before the attempt counts as failed.

    Returns:
        ``N`` float64 ``(4, 4)`` ``T_world_from_obj`` (numpy), in the order of ``meshes``.

    Raises:
        MeshError: a mesh is not a usable ``trimesh.Trimesh`` (or ``meshes`` is empty).
        ShapeError: ``table_size``, ``region``, ``masses`` or ``parts`` of the wrong shape/length.
        NonFiniteError: ``region`` contains NaN or inf.
        SimParameterError: a value out of range, an unknown ``mode``, a bad ``rng``, a region
            outside the table.
        PlacementError: ``"upright"`` objects do not fit into ``region`` without overlap.
        SettleError: no attempt settled (all reasons in the message).
    """
    result = settle_scene(
        meshes,
        rng,
        mode=mode,
        table_size=table_size,
        region=region,
        drop_height=drop_height,
        max_time=max_time,
        masses=masses,
        density=density,
        friction=friction,
        parts=parts,
        max_attempts=max_attempts,
        timestep=timestep,
        rest_lin_vel=rest_lin_vel,
        rest_ang_vel=rest_ang_vel,
        on_table_tol=on_table_tol,
    )
    return [np.array(T) for T in result.poses]


def _region(region: object, sx: float, sy: float) -> np.ndarray:
    if region is None:
        return np.array([[-sx / 4, -sy / 4], [sx / 4, sy / 4]])
    arr = np.asarray(region, dtype=np.float64)
    if arr.shape != (2, 2):
        raise ShapeError(f"region: expected (2, 2) [[x_min, y_min], [x_max, y_max]], got shape {arr.shape}")
    check_finite(arr, "region")
    if np.any(arr[0] > arr[1]):
        raise SimParameterError(f"region: minimum exceeds maximum: {arr.tolist()}")
    half = np.array([sx / 2, sy / 2])
    if np.any(np.abs(arr) > half + 1e-12):
        raise SimParameterError(f"region: {arr.tolist()} extends beyond the table top (+-{half.tolist()} m)")
    return arr


def _masses(meshes: Sequence[trimesh.Trimesh], masses: Sequence[float] | None, density: float) -> list[float]:
    if masses is not None:
        arr = np.asarray(masses, dtype=np.float64)
        if arr.shape != (len(meshes),):
            raise ShapeError(f"masses: expected shape ({len(meshes)},), got {arr.shape}")
        return [positive_float(m, f"masses[{i}]") for i, m in enumerate(arr)]
    rho = positive_float(density, "density")
    out = []
    for m in meshes:
        vol = float(m.volume) if m.is_watertight and m.volume > 0 else float(m.convex_hull.volume)
        out.append(rho * vol)
    return out

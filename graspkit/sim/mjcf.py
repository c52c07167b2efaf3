"""Programmatic MuJoCo scenes: a table and free bodies made of convex parts.

Built in memory with :class:`mujoco.MjSpec` (no XML or mesh files on disk). The scene is meant
to be reused beyond settling (e.g. a floating-gripper grasp trial adds its own bodies through
:attr:`SceneBuilder.spec` before :meth:`SceneBuilder.compile`).

Conventions:
    * World frame = graspkit's base frame: z up, metres, gravity ``(0, 0, -9.81)`` m/s².
    * The table is a static box whose top face is the plane ``z = 0``, centred on the origin in
      x and y.
    * A free body's frame is the object's mesh frame: the parts are given in that frame, and
      :func:`body_poses` returns ``T_world_from_obj``. MuJoCo internally re-centres each mesh on
      its centroid and principal axes, but compensates in the geom offset, so the body frame is
      exactly the frame the parts were written in (pinned by a test).
    * MuJoCo quaternions are **(w, x, y, z)** (scalar first), as in ``MjData.xquat`` and the
      free joint's ``qpos[3:7]``, which is graspkit's quaternion convention:
      :func:`graspkit.core.se3.rotmat_to_quat_wxyz` and :func:`~graspkit.core.se3.quat_wxyz_to_rotmat`
      convert. A free joint's ``qpos`` is ``(x, y, z, qw, qx, qy, qz)`` of the body frame in the
      world; its ``qvel`` is the world-frame linear velocity of the body origin followed by the
      angular velocity in the body frame.
    * Names: body ``name``; its geoms ``"{name}/part{k}"``, meshes ``"{name}/mesh{k}"``; the
      free joint ``"{name}/free"``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
import trimesh

from graspkit.core.arrays import Array, as_float_array, to_numpy
from graspkit.core.checks import check_finite, check_pose, check_shape
from graspkit.core.errors import ShapeError
from graspkit.core.se3 import rotmat_to_quat_wxyz
from graspkit.sim.errors import MeshError, SimParameterError

Friction = float | Sequence[float]

DEFAULT_FRICTION: tuple[float, float, float] = (0.8, 0.005, 0.0001)
"""(sliding, torsional, rolling) friction. Sliding is a coefficient; torsional and rolling are
lengths in metres (MuJoCo's convention). MuJoCo combines two geoms' friction with ``max``."""

DEFAULT_CONDIM = 4
"""Contact dimensionality: 4 = sliding + torsional friction. Torsional friction stops objects
spinning in place on the table, which otherwise delays coming to rest."""


# ----------------------------------------------------------------------------- validation


def positive_float(x: object, name: str, *, allow_zero: bool = False) -> float:
    """``x`` as a finite float > 0 (``>= 0`` with ``allow_zero``), else :class:`SimParameterError`."""
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise SimParameterError(f"{name}: expected a number, got {x!r}") from exc
    if not np.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise SimParameterError(f"{name}: expected a finite number {bound}, got {x!r}")
    return v


def friction_triple(friction: Friction, name: str = "friction") -> tuple[float, float, float]:
    """A sliding coefficient (torsional and rolling from :data:`DEFAULT_FRICTION`) or a full
    ``(sliding, torsional, rolling)`` triple, validated (sliding > 0, the others >= 0)."""
    try:
        arr = np.atleast_1d(np.asarray(friction, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise SimParameterError(
            f"{name}: expected a number or (sliding, torsional, rolling), got {friction!r}"
        ) from exc
    if arr.shape == (1,):
        arr = np.array([arr[0], DEFAULT_FRICTION[1], DEFAULT_FRICTION[2]])
    if arr.shape != (3,):
        raise ShapeError(f"{name}: expected a number or (sliding, torsional, rolling), got shape {arr.shape}")
    positive_float(arr[0], f"{name}[0] (sliding)")
    positive_float(arr[1], f"{name}[1] (torsional)", allow_zero=True)
    positive_float(arr[2], f"{name}[2] (rolling)", allow_zero=True)
    return float(arr[0]), float(arr[1]), float(arr[2])


# ----------------------------------------------------------------------------- builder


class SceneBuilder:
    """Incrementally builds a MuJoCo model: a table and named free bodies of convex parts.

    Args:
        timestep: integration step in seconds.
        gravity: ``(3,)`` m/s² in the world frame.
        model_name: MuJoCo model name.

    Attributes:
        spec: the underlying :class:`mujoco.MjSpec`, for additions this class does not cover
            (mocap bodies, actuators, cameras). Edit it before :meth:`compile`.

    Example:
        >>> import trimesh
        >>> b = SceneBuilder()
        >>> b.add_table((0.6, 0.6))
        'table'
        >>> b.add_free_body("box", [trimesh.creation.box((0.1, 0.1, 0.1))], np.eye(4))
        'box'
        >>> model = b.compile()
    """

    def __init__(
        self,
        *,
        timestep: float = 0.002,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        model_name: str = "graspkit_scene",
    ) -> None:
        self.spec = mujoco.MjSpec()
        self.spec.modelname = model_name
        self.spec.option.timestep = positive_float(timestep, "timestep")
        g = np.asarray(gravity, dtype=np.float64)
        check_shape(g, (3,), "gravity", batch_ndim=0)
        check_finite(g, "gravity")
        self.spec.option.gravity = g.tolist()
        self._names: set[str] = set()
        self._free_bodies: list[str] = []

    @property
    def free_bodies(self) -> list[str]:
        """Names of the free bodies, in the order they were added."""
        return list(self._free_bodies)

    def _claim(self, name: object) -> str:
        if not isinstance(name, str) or not name or "/" in name:
            raise SimParameterError(f"name: expected a non-empty string without '/', got {name!r}")
        if name in self._names:
            raise SimParameterError(f"name: {name!r} is already used in this scene")
        self._names.add(name)
        return name

    def add_table(
        self,
        size: Sequence[float] = (0.6, 0.6),
        *,
        thickness: float = 0.05,
        friction: Friction = DEFAULT_FRICTION,
        name: str = "table",
    ) -> str:
        """Add a static box table with its top face at ``z = 0``, centred on the origin.

        Args:
            size: ``(sx, sy)`` extent of the top in metres along world x and y.
            thickness: box height in metres (the box spans ``z`` in ``[-thickness, 0]``).
            friction: see :func:`friction_triple`.
            name: geom name.

        Returns:
            The geom name.
        """
        sx, sy = _size2(size, "size")
        th = positive_float(thickness, "thickness")
        fr = friction_triple(friction)
        name = self._claim(name)
        self.spec.worldbody.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[sx / 2, sy / 2, th / 2],
            pos=[0.0, 0.0, -th / 2],
            friction=list(fr),
            condim=DEFAULT_CONDIM,
        )
        return name

    def add_free_body(
        self,
        name: str,
        parts: Sequence[trimesh.Trimesh],
        pose: Array | None = None,
        *,
        density: float = 500.0,
        mass: float | None = None,
        friction: Friction = DEFAULT_FRICTION,
        condim: int = DEFAULT_CONDIM,
        rgba: Sequence[float] | None = None,
    ) -> str:
        """Add a body with a free joint whose collision shape is the union of convex ``parts``.

        Args:
            name: body name (unique in the scene, no ``/``).
            parts: convex meshes in the body (object) frame, metres — e.g. from
                :func:`graspkit.sim.convex.convex_parts`. MuJoCo uses each part's convex hull.
            pose: ``(4, 4)`` initial ``T_world_from_obj``; identity if ``None``.
            density: kg/m³, used when ``mass`` is ``None`` (each part's own hull volume, so
                overlapping parts count twice).
            mass: total mass in kg, split over the parts in proportion to their volumes.
            friction: see :func:`friction_triple`.
            condim: MuJoCo contact dimensionality, one of 1, 3, 4, 6.
            rgba: optional colour of every part.

        Returns:
            The body name.
        """
        if pose is None:
            T = np.eye(4)
        else:
            T = as_float_array(to_numpy(pose))
            check_pose(T, "pose", batch_ndim=0)
            T = T.astype(np.float64)
        parts = list(parts)
        if not parts:
            raise MeshError(f"parts of body {name!r}: expected at least one convex part, got none")
        volumes = []
        for k, p in enumerate(parts):
            if not isinstance(p, trimesh.Trimesh) or len(p.vertices) < 4 or not np.all(np.isfinite(p.vertices)):
                raise MeshError(f"parts[{k}] of body {name!r}: expected a finite trimesh.Trimesh with >= 4 vertices")
            vol = float(p.convex_hull.volume) if len(p.faces) >= 4 else 0.0
            if not vol > 0.0:
                raise MeshError(f"parts[{k}] of body {name!r}: convex hull has zero volume")
            volumes.append(vol)
        if mass is None:
            rho = positive_float(density, "density")
        else:
            total = positive_float(mass, "mass")
        fr = friction_triple(friction)
        if condim not in (1, 3, 4, 6):
            raise SimParameterError(f"condim: expected 1, 3, 4 or 6, got {condim!r}")
        name = self._claim(name)

        body = self.spec.worldbody.add_body(
            name=name, pos=T[:3, 3].tolist(), quat=rotmat_to_quat_wxyz(T[:3, :3]).tolist()
        )
        body.add_freejoint(name=f"{name}/free")
        vsum = float(np.sum(volumes))
        for k, (p, vol) in enumerate(zip(parts, volumes)):
            mesh = self.spec.add_mesh(name=f"{name}/mesh{k}")
            mesh.uservert = np.asarray(p.vertices, dtype=np.float32).ravel().tolist()
            mesh.userface = np.asarray(p.faces, dtype=np.int32).ravel().tolist()
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
            geom = body.add_geom(
                name=f"{name}/part{k}",
                type=mujoco.mjtGeom.mjGEOM_MESH,
                meshname=f"{name}/mesh{k}",
                friction=list(fr),
                condim=int(condim),
            )
            if mass is None:
                geom.density = rho
            else:
                geom.mass = total * vol / vsum
            if rgba is not None:
                geom.rgba = list(rgba)
        self._free_bodies.append(name)
        return name

    def compile(self) -> mujoco.MjModel:
        """Compile the spec into a :class:`mujoco.MjModel` (the spec stays editable)."""
        return self.spec.compile()


def _size2(size: Sequence[float], name: str) -> tuple[float, float]:
    arr = np.asarray(size, dtype=np.float64)
    if arr.shape != (2,):
        raise ShapeError(f"{name}: expected (2,) extents (x, y), got shape {arr.shape}")
    return positive_float(arr[0], f"{name}[0]"), positive_float(arr[1], f"{name}[1]")


# ----------------------------------------------------------------------------- state access


def body_ids(model: mujoco.MjModel, names: Sequence[str]) -> np.ndarray:
    """``(N,)`` MuJoCo body ids of ``names``; :class:`SimParameterError` for an unknown name."""
    ids = []
    for n in names:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
        if i < 0:
            raise SimParameterError(f"names: no body named {n!r} in the model")
        ids.append(i)
    return np.asarray(ids, dtype=np.int64)


def _free_qpos_addresses(model: mujoco.MjModel, names: Sequence[str]) -> np.ndarray:
    ids = body_ids(model, names)
    adr = []
    for n, b in zip(names, ids):
        j = model.body_jntadr[b]
        if model.body_jntnum[b] != 1 or model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE:
            raise SimParameterError(f"names: body {n!r} is not a free body")
        adr.append((model.jnt_qposadr[j], model.jnt_dofadr[j]))
    return np.asarray(adr, dtype=np.int64).reshape(-1, 2)


def set_free_body_poses(model: mujoco.MjModel, data: mujoco.MjData, names: Sequence[str], poses: Array) -> None:
    """Write ``poses`` ``(N, 4, 4)`` ``T_world_from_obj`` into the free joints of ``names``,
    zero their velocities and run ``mj_forward`` so that ``data.xpos``/``xmat`` are current."""
    T = as_float_array(to_numpy(poses))
    check_pose(T, "poses", batch_ndim=1)
    if T.shape[0] != len(names):
        raise ShapeError(f"poses: has {T.shape[0]} entries but names has {len(names)}")
    T = T.astype(np.float64)
    adr = _free_qpos_addresses(model, names)
    q = rotmat_to_quat_wxyz(T[:, :3, :3])
    for (qa, da), Ti, qi in zip(adr, T, q):
        data.qpos[qa : qa + 3] = Ti[:3, 3]
        data.qpos[qa + 3 : qa + 7] = qi
        data.qvel[da : da + 6] = 0.0
    mujoco.mj_forward(model, data)


def body_poses(model: mujoco.MjModel, data: mujoco.MjData, names: Sequence[str]) -> np.ndarray:
    """``(N, 4, 4)`` float64 ``T_world_from_body`` of ``names`` from ``data.xpos``/``data.xmat``
    (valid after ``mj_forward`` or ``mj_step``)."""
    ids = body_ids(model, names)
    T = np.zeros((len(ids), 4, 4))
    T[:, :3, :3] = data.xmat[ids].reshape(-1, 3, 3)
    T[:, :3, 3] = data.xpos[ids]
    T[:, 3, 3] = 1.0
    return T


def free_body_velocities(model: mujoco.MjModel, data: mujoco.MjData, names: Sequence[str]) -> np.ndarray:
    """``(N, 6)`` free-joint velocities of ``names``: world-frame linear velocity (m/s) of the
    body origin, then body-frame angular velocity (rad/s)."""
    adr = _free_qpos_addresses(model, names)
    return np.stack([data.qvel[da : da + 6] for da in adr[:, 1]]) if len(adr) else np.zeros((0, 6))

"""Physics grasp trials in MuJoCo with a floating parallel-jaw hand (VGN/GIGA-style evaluation).

A trial executes one grasp on objects resting on a table and reports whether the target object
is still held after lifting (and, optionally, shaking):

1. **pre-grasp**: the open hand is placed ``pregrasp_offset`` back along ``-approach`` from the
   grasp pose; any contact of the hand there fails the trial with
   :attr:`TrialOutcome.COLLISION_PREGRASP`.
2. **approach**: the hand moves along ``+approach`` to the grasp pose; any hand contact with
   anything (table, target or another object), checked every ``control_steps`` physics steps
   (10 ms by default), fails with :attr:`TrialOutcome.COLLISION_APPROACH` (VGN's rule: grasps
   must be reachable without touching the scene).
3. **close**: both fingers close with a force-limited position servo (``grip_force`` per pad);
   unless the target touches both fingers afterwards the trial fails with
   :attr:`TrialOutcome.NO_CONTACT`.
4. **lift**: the hand rises ``lift_height`` along world ``+z``; the target must still touch both
   fingers, be clear of the table and have its centre of mass raised by at least
   ``min_lift_fraction * lift_height``, else :attr:`TrialOutcome.SLIPPED_LIFT`.
5. **shake** (optional): ``shake_cycles`` sinusoidal wiggles (small rotations about the grasp
   centre plus horizontal shifts, axes drawn from the trial's seed); the same test as after the
   lift, else :attr:`TrialOutcome.SLIPPED_SHAKE`.

A simulation that goes unstable (MuJoCo's bad-acceleration warning, non-finite state) ends with
:attr:`TrialOutcome.UNSTABLE`. Nothing is dropped: every trial returns a :class:`TrialResult`.

Hand model (built from :class:`~graspkit.core.gripper.ParallelJawGripper`'s collision boxes):
    * A **mocap body** ``"hand/base"`` is put at the grasp pose of each trial (``T_world_from_grasp``,
      canonical gripper frame: ``+z`` approach, ``+x`` closing, origin at the hand base). Below it
      the body ``"hand"`` hangs on a 6-DoF chain: three slide joints along the grasp frame's
      ``x, y, z`` then three hinges about the grasp frame's axes through the grasp centre
      ``(0, 0, contact_depth)``, each driven by a force-limited position actuator (an arm in
      Cartesian impedance control: stiffness ``arm_stiffness`` N/m, ``arm_rot_stiffness`` N m/rad,
      critically damped, forces capped at ``arm_force`` N and ``arm_torque`` N m). The hand and
      fingers are gravity-compensated (``gravcomp = 1``), as an arm holds its hand up.
      Why not a free joint welded to a mocap body: MuJoCo's weld constraint has no force limit,
      so a hand driven into the table or an object is pulled on with whatever force the solver
      needs, and its stiffness is a constraint softness rather than a servo gain. The joint chain
      reaches every pose (it is re-based per trial by moving the mocap body; only the lift and
      the small shake motions happen in joint space, so the hinge chain stays far from gimbal
      lock) with bounded, known actuator forces, like a real arm's.
    * The palm (``"hand/palm"``) and the fingers ``"hand/finger_1"`` (at ``-x``, the ``P1`` side) and
      ``"hand/finger_2"`` (at ``+x``) are the gripper's collision boxes. The fingers' inner faces are
      the pads; they slide on prismatic joints along the closing axis, ``q = 0`` fully open
      (inner faces at ``x = -+max_width/2``) to ``q = max_width/2`` (touching), so the opening is
      ``max_width - q1 - q2``. Each is driven by a position servo whose force saturates at
      ``grip_force`` (N): the servo's set point runs ``close_overtravel`` past fully closed, so a pad
      blocked by an object presses with the full ``grip_force`` (the Franka hand's continuous grip
      force is 70 N; the default 40 N lies in the 20-70 N range such hands are run at).
    * Friction: a pad-object contact uses the object's ``friction`` (the object's geoms have a
      higher MuJoCo ``priority``), unless ``pad_friction`` is set, which then applies to every
      hand contact. Object-object and object-table contacts combine the two geoms' friction with
      MuJoCo's rule (``max``). The table is :meth:`graspkit.sim.mjcf.SceneBuilder.add_table`'s.

Frames and units: world = base frame, z up, metres, table top ``z = 0``; poses are ``(4, 4)``
``T_world_from_x``; MuJoCo quaternions are ``(w, x, y, z)``. Time in seconds, forces in N.

Speed (``python benchmarks/trial_speed.py``; 2 shared cores, MuJoCo 4.0.1): 8-16 ms of CPU per
trial without shaking (one box; four objects with labelled grasps), 20-32 ms with shaking, i.e.
about 2000-4000 trials per minute per free core. About 90 % of it is MuJoCo's step (collision
detection ~40 %, constraint solver ~25 %), ~10 % the Python control loop (a
:func:`mujoco.rollout` replay of :meth:`GraspTrialSim.rollout_inputs` is that much faster).
Sleeping islands (``sleep``) cut the four-object case by 3x.

Determinism: MuJoCo is deterministic and each trial starts from ``mj_resetData``, so a trial is a
function of (scene, grasp, width, seed, config) only, whichever worker thread runs it and in
whatever order. The seed drives the optional pose noise and the shake axes.

Example:
    >>> import numpy as np, trimesh
    >>> box = trimesh.creation.box((0.05, 0.05, 0.05))
    >>> T_obj = np.eye(4); T_obj[2, 3] = 0.025
    >>> T_grasp = np.diag([1.0, -1.0, -1.0, 1.0]); T_grasp[2, 3] = 0.025 + 0.1034  # top-down
    >>> run_grasp_trial([(box, T_obj, 0.2)], T_grasp, 0.05).outcome.value
    'success'
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import mujoco
import numpy as np
import trimesh
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from graspkit.core.arrays import Array, as_float_array, smoothstep, to_numpy
from graspkit.core.checks import check_finite, check_pose
from graspkit.core.errors import ShapeError, WidthError, format_indices
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.se3 import rotmat_from_axis_angle, rotmat_to_quat_wxyz
from graspkit.sim.convex import check_mesh, convex_parts
from graspkit.sim.errors import MeshError, SimParameterError
from graspkit.sim.mjcf import (
    DEFAULT_FRICTION,
    Friction,
    SceneBuilder,
    _size2,
    body_poses,
    friction_triple,
)

__all__ = [
    "ROLLOUT_CONTROL_SPEC",
    "GraspTrialSim",
    "SceneObject",
    "TrialBatch",
    "TrialConfig",
    "TrialOutcome",
    "TrialResult",
    "run_grasp_trial",
    "run_trials",
    "trial_opening",
]

# Owners of geoms (what a contact touched): objects are 0..N-1, the rest negative.
_TABLE, _PALM, _FINGER_1, _FINGER_2 = -1, -2, -3, -4


def _is_hand(owner: np.ndarray) -> np.ndarray:
    return (owner >= _FINGER_2) & (owner <= _PALM)


_HAND_JOINTS = ("slide_x", "slide_y", "slide_z", "hinge_x", "hinge_y", "hinge_z")
_OBJECT_PRIORITY, _PAD_PRIORITY = 1, 2

ROLLOUT_CONTROL_SPEC = int(
    mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
)
"""``control_spec`` of :meth:`GraspTrialSim.rollout_inputs`' controls for :func:`mujoco.rollout`."""


class TrialOutcome(str, Enum):
    """How a grasp trial ended (``value`` is the human-readable reason)."""

    SUCCESS = "success"
    COLLISION_PREGRASP = "collision at pre-grasp"
    COLLISION_APPROACH = "collision on approach"
    NO_CONTACT = "no contact"
    SLIPPED_LIFT = "slipped during lift"
    SLIPPED_SHAKE = "slipped during shake"
    UNSTABLE = "simulation unstable"


class TrialConfig(BaseModel):
    """Parameters of a grasp trial: motion, hand, contact and solver (SI units).

    Motion:
        pregrasp_offset: distance (m) the pre-grasp pose lies back along ``-approach``.
        approach_speed: m/s of the approach (smooth minimum-jerk-like ramp, same mean speed).
        open_margin: ``None`` opens the fingers fully (``max_width``, as VGN/GIGA do); a value opens
            them to ``min(width + open_margin, max_width)``.
        close_time: seconds the finger set points take from open to closed.
        close_overtravel: metres the finger set point runs past fully closed (so that a blocked
            pad presses with the full ``grip_force`` whatever the object's width).
        lift_height: metres the hand rises along world ``+z``.
        lift_speed: m/s of the lift (smooth ramp).
        dwell_time: seconds of rest after the approach, the close, the lift and the shake.
        shake: whether to shake after the lift.
        shake_cycles, shake_frequency: number of sine periods and their frequency (Hz).
        shake_angle: amplitude (rad) of the rotation about a random axis through the grasp centre.
        shake_shift: amplitude (m) of the shift along a random horizontal world direction. The
            default 0.02 m at 2 Hz is a peak acceleration of ``(2 pi f)^2 a`` = 3.2 m/s².
        pose_noise_translation, pose_noise_rotation: standard deviations (m, rad) of an isotropic
            Gaussian translation and rotation vector applied to the grasp pose (in the grasp frame)
            before the trial; 0 = execute the grasp exactly.
        min_lift_fraction: the target's centre of mass must have risen by at least this fraction
            of ``lift_height`` to count as lifted.
    Hand:
        grip_force: N each pad presses with when closed on an object.
        hand_mass, finger_mass: kg of the palm box and of each finger box.
        finger_armature: kg of reflected motor inertia on each finger joint.
        arm_stiffness, arm_rot_stiffness: translational (N/m) and rotational (N m/rad) servo gains
            of the floating hand; the servos are critically damped.
        arm_force, arm_torque: force (N) and torque (N m) limits of those servos.
        pad_friction: ``None`` = pad contacts use the object's friction; otherwise a sliding
            coefficient or ``(sliding, torsional, rolling)`` for every hand contact.
        condim: MuJoCo contact dimensionality of the hand geoms (4 = with torsional friction,
            which resists an object pivoting about the closing axis).
        contact_solref, contact_solimp: MuJoCo ``solref``/``solimp`` of every contact of the trial
            (table, objects, hand) and of the finger joint limits. MuJoCo's defaults
            (``(0.02, 1)``, ``(0.9, 0.95, 0.001)``) let a 40 N pad sink about 1 mm into the object
            (measured); the stiffer defaults here keep it to about 0.2 mm (``timeconst`` stays
            >= 2 ``timestep``, as MuJoCo requires for stability).
    Solver (Newton, elliptic friction cones, ``implicitfast`` integrator):
        timestep: physics step (s). Measured on 128 noisy probe trials (8 grasps, shake on):
            0.002 s gives the same outcome as 0.001 s in 127, while 0.004 s lets a third of the
            held objects slip.
        control_steps: physics steps per set-point update and approach-collision check.
        iterations, ls_iterations: Newton solver and line-search iteration caps.
        impratio: frictional-to-normal impedance ratio. MuJoCo suggests > 1 against slip in
            grasping, but with MuJoCo 4.0.1's warm-started Newton solver ``impratio = 10``
            converged to wrong solutions when contacts appeared or vanished (objects squeezed out
            of the grip or thrown upwards; cold-start Newton and PGS disagreed with it), while
            ``impratio = 1`` agrees with both on every probe, so 1 is the default.
        sleep: MuJoCo's sleeping islands: objects at rest are frozen and skipped (no contacts,
            no dynamics) until something awake touches them; the hand has actuators and never
            sleeps. Measured on 100 labelled grasps in a 4-object scene: 52 -> 16 ms CPU per
            trial (34 vs 106 ms with shaking), the same outcome in 100 of 100.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    pregrasp_offset: float = Field(0.05, gt=0)
    approach_speed: float = Field(0.2, gt=0)
    open_margin: float | None = Field(None, ge=0)
    close_time: float = Field(0.25, gt=0)
    close_overtravel: float = Field(0.01, gt=0)
    lift_height: float = Field(0.1, gt=0)
    lift_speed: float = Field(0.25, gt=0)
    dwell_time: float = Field(0.1, ge=0)
    shake: bool = False
    shake_cycles: int = Field(2, ge=1)
    shake_frequency: float = Field(2.0, gt=0)
    shake_angle: float = Field(0.2, ge=0)
    shake_shift: float = Field(0.02, ge=0)
    pose_noise_translation: float = Field(0.0, ge=0)
    pose_noise_rotation: float = Field(0.0, ge=0)
    min_lift_fraction: float = Field(0.5, gt=0, le=1)

    grip_force: float = Field(40.0, gt=0)
    hand_mass: float = Field(0.73, gt=0)
    finger_mass: float = Field(0.015, gt=0)
    finger_armature: float = Field(0.05, ge=0)
    arm_stiffness: float = Field(5000.0, gt=0)
    arm_rot_stiffness: float = Field(100.0, gt=0)
    arm_force: float = Field(100.0, gt=0)
    arm_torque: float = Field(10.0, gt=0)
    pad_friction: float | tuple[float, float, float] | None = None
    condim: int = 4
    contact_solref: tuple[float, float] = (0.005, 1.0)
    contact_solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)

    timestep: float = Field(0.002, gt=0)
    control_steps: int = Field(5, ge=1)
    iterations: int = Field(50, ge=1)
    ls_iterations: int = Field(20, ge=1)
    impratio: float = Field(1.0, ge=1)
    sleep: bool = True


def trial_opening(config: TrialConfig, widths: Array | float, max_width: float) -> np.ndarray:
    """How far the trial opens the hand before closing (m), per grasp of width ``widths`` (m):
    ``max_width`` when ``config.open_margin`` is ``None``, else ``min(width + open_margin,
    max_width)``; same shape as ``widths``."""
    w = np.asarray(widths, dtype=np.float64)
    if config.open_margin is None:
        return np.full(w.shape, float(max_width))
    return np.minimum(w + config.open_margin, max_width)


def _make_config(config: TrialConfig | None, overrides: dict[str, Any]) -> TrialConfig:
    if config is not None and not isinstance(config, TrialConfig):
        raise SimParameterError(f"config: expected a TrialConfig or None, got {type(config).__name__}")
    base = {} if config is None else config.model_dump()
    try:
        cfg = TrialConfig(**{**base, **overrides})
    except ValidationError as exc:
        raise SimParameterError(f"grasp trial configuration: {exc}") from exc
    if cfg.condim not in (1, 3, 4, 6):
        raise SimParameterError(f"condim: expected 1, 3, 4 or 6, got {cfg.condim!r}")
    if cfg.pad_friction is not None:
        friction_triple(cfg.pad_friction, "pad_friction")
    return cfg


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One object of a trial scene.

    Attributes:
        mesh: closed ``trimesh.Trimesh`` in the object frame (metres).
        pose: ``(4, 4)`` ``T_world_from_obj`` (e.g. from :func:`graspkit.sim.settle.settle_objects`).
        mass: kg; ``None`` = ``density`` x the convex parts' volume.
        density: kg/m³ when ``mass`` is ``None``.
        friction: sliding coefficient or ``(sliding, torsional, rolling)``.
        parts: convex parts in the object frame; ``None`` = :func:`graspkit.sim.convex.convex_parts`
            of ``mesh`` (V-HACD, cached; a convex mesh is its own hull).
    """

    mesh: trimesh.Trimesh
    pose: np.ndarray
    mass: float | None = None
    density: float = 500.0
    friction: Friction = DEFAULT_FRICTION
    parts: Sequence[trimesh.Trimesh] | None = None

    @classmethod
    def coerce(cls, obj: object, index: int) -> SceneObject:
        """A :class:`SceneObject`, or a tuple ``(mesh, pose[, mass[, friction]])``, as a SceneObject."""
        if isinstance(obj, SceneObject):
            return obj
        if isinstance(obj, (tuple, list)) and 2 <= len(obj) <= 4:
            return cls(*obj)
        raise SimParameterError(
            f"scene_objects[{index}]: expected a SceneObject or (mesh, pose[, mass[, friction]]), "
            f"got {type(obj).__name__}"
        )


@dataclass(frozen=True, eq=False)
class TrialResult:
    """Outcome of one grasp trial.

    Attributes:
        success: ``outcome is TrialOutcome.SUCCESS``.
        outcome: how the trial ended; ``outcome.value`` is the reason in words.
        detail: what exactly happened (what was hit, what the fingers touch, heights).
        target: index of the target object in the scene.
        seed: the trial's integer seed (``None`` when a ``Generator`` was passed).
        grasp_pose: ``(4, 4)`` ``T_world_from_grasp`` executed (after pose noise).
        width_closed: finger opening (m) at the end of the close phase; ``None`` if not reached.
        grip_force: total normal force (N) of finger 1's pad on the target at the end of the close
            phase (about ``grip_force`` when the object is gripped); ``None`` if not reached.
        lift: rise (m) of the target's centre of mass at the last hold check; ``None`` if none.
        sim_time: simulated seconds.
        object_poses: ``(N, 4, 4)`` final ``T_world_from_obj`` of every object.
        hand_pose: ``(4, 4)`` final ``T_world_from_hand`` (canonical gripper frame).
        width_final: final finger opening (m).
    """

    success: bool
    outcome: TrialOutcome
    detail: str
    target: int
    seed: int | None
    grasp_pose: np.ndarray
    width_closed: float | None
    grip_force: float | None
    lift: float | None
    sim_time: float
    object_poses: np.ndarray
    hand_pose: np.ndarray
    width_final: float


@dataclass(frozen=True, eq=False)
class TrialBatch:
    """Results of :func:`run_trials`, in grasp order, with batch figures.

    Attributes:
        results: one :class:`TrialResult` per grasp.
        wall_time: seconds of wall clock for the trials (model building excluded).
    """

    results: tuple[TrialResult, ...]
    wall_time: float = field(default=0.0)

    @property
    def success(self) -> np.ndarray:
        """``(N,)`` bool."""
        return np.array([r.success for r in self.results], dtype=bool)

    @property
    def outcomes(self) -> list[TrialOutcome]:
        return [r.outcome for r in self.results]

    @property
    def success_rate(self) -> float:
        """Fraction of successful trials (``nan``-free: an empty batch raises)."""
        if not self.results:
            raise SimParameterError("success_rate: the batch is empty")
        return float(self.success.mean())

    def counts(self) -> dict[TrialOutcome, int]:
        """Number of trials per outcome (every outcome listed, zeros included)."""
        out = {o: 0 for o in TrialOutcome}
        for r in self.results:
            out[r.outcome] += 1
        return out


# ----------------------------------------------------------------------------- helpers


def _n_chunks(duration: float, chunk_dt: float) -> int:
    return max(1, int(np.ceil(duration / chunk_dt - 1e-9)))


def _coerce_seed(seed: object, name: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise SimParameterError(f"{name}: expected a non-negative integer seed, got {seed!r}")
    return int(seed)


def _seed_list(seeds: int | Sequence[int], n: int) -> list[int]:
    """Per-trial seeds: an int ``s`` means ``s, s + 1, ..., s + n - 1``."""
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        base = _coerce_seed(seeds, "seeds")
        return [base + i for i in range(n)]
    try:
        out = [_coerce_seed(s, f"seeds[{i}]") for i, s in enumerate(seeds)]  # type: ignore[union-attr]
    except TypeError as exc:
        raise SimParameterError(f"seeds: expected an int or a sequence of ints, got {seeds!r}") from exc
    if len(out) != n:
        raise ShapeError(f"seeds: has {len(out)} entries but grasp_poses has {n}")
    return out


# ----------------------------------------------------------------------------- simulator


class GraspTrialSim:
    """A compiled trial scene (objects, table, floating hand) that runs many grasp trials.

    Build once per scene and call :meth:`run` / :meth:`run_batch`: the model is compiled once and
    every trial starts from ``mj_resetData``. One call at a time per instance (calls share the
    ``MjData`` of :attr:`data`); :meth:`run_batch` runs its own worker threads.

    Args:
        scene_objects: :class:`SceneObject` s or tuples ``(mesh, T_world_from_obj[, mass[, friction]])``;
            objects are bodies ``"obj0"``, ``"obj1"``, ... in this order.
        gripper: hand geometry; default the Franka Panda hand.
        config: :class:`TrialConfig`; keyword ``overrides`` replace its fields.
        table_size: ``(sx, sy)`` m of the table top (centred on the origin, top at ``z = 0``);
            default: covers every object's footprint with 0.2 m to spare, at least 0.6 x 0.6.

    Attributes:
        model: the compiled :class:`mujoco.MjModel` (shared, read-only during trials).
        config, gripper: as given (defaults filled in).
        objects: the :class:`SceneObject` s; initial_poses: ``(N, 4, 4)`` their poses.
        object_names: MuJoCo body names ``("obj0", ...)``.

    Raises:
        MeshError: an object mesh or its parts are unusable, or there are no objects.
        ShapeError, NonFiniteError, NotARotationError: a bad object pose.
        SimParameterError: a bad config value, mass, friction or table size.
    """

    def __init__(
        self,
        scene_objects: Sequence[SceneObject | tuple],
        *,
        gripper: ParallelJawGripper | None = None,
        config: TrialConfig | None = None,
        table_size: Sequence[float] | None = None,
        **overrides: Any,
    ) -> None:
        self.config = cfg = _make_config(config, overrides)
        if gripper is None:
            gripper = ParallelJawGripper.panda()
        if not isinstance(gripper, ParallelJawGripper):
            raise SimParameterError(f"gripper: expected a ParallelJawGripper, got {type(gripper).__name__}")
        self.gripper = gripper
        objs = [SceneObject.coerce(o, i) for i, o in enumerate(scene_objects)]
        if not objs:
            raise MeshError("scene_objects: expected at least one object, got none")
        self.objects = tuple(objs)
        poses = []
        for i, o in enumerate(objs):
            check_mesh(o.mesh, f"scene_objects[{i}].mesh")
            T = as_float_array(to_numpy(o.pose))
            check_pose(T, f"scene_objects[{i}].pose", batch_ndim=0)
            poses.append(T.astype(np.float64))
        self.initial_poses = np.stack(poses)

        b = SceneBuilder(timestep=cfg.timestep, model_name="graspkit_grasp_trial")
        b.add_table(self._table_size(table_size))
        b.spec.geom("table").solref, b.spec.geom("table").solimp = list(cfg.contact_solref), list(cfg.contact_solimp)
        names = []
        for i, o in enumerate(objs):
            parts = convex_parts(o.mesh) if o.parts is None else list(o.parts)
            names.append(
                b.add_free_body(
                    f"obj{i}", parts, self.initial_poses[i], density=o.density, mass=o.mass, friction=o.friction
                )
            )
            for k in range(len(parts)):
                geom = b.spec.geom(f"obj{i}/part{k}")
                geom.priority = _OBJECT_PRIORITY
                geom.solref, geom.solimp = list(cfg.contact_solref), list(cfg.contact_solimp)
        self.object_names = tuple(names)
        self._add_hand(b.spec)
        opt = b.spec.option
        opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
        opt.impratio = cfg.impratio
        opt.iterations = cfg.iterations
        opt.ls_iterations = cfg.ls_iterations
        if cfg.sleep:
            opt.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
        self.model = b.compile()
        self._index_model()
        self._data = mujoco.MjData(self.model)

    @property
    def data(self) -> mujoco.MjData:
        """The ``MjData`` single-worker trials run in: after :meth:`run` it holds that trial's
        final state (for inspection or rendering; the next trial resets it)."""
        return self._data

    # ------------------------------------------------------------------ building
    def _table_size(self, table_size: Sequence[float] | None) -> tuple[float, float]:
        if table_size is not None:
            return _size2(table_size, "table_size")
        reach = 0.0
        for o, T in zip(self.objects, self.initial_poses):
            v = np.asarray(o.mesh.vertices) @ T[:3, :3].T + T[:3, 3]
            reach = max(reach, float(np.abs(v[:, :2]).max()))
        side = max(0.6, 2.0 * (reach + 0.2))
        return side, side

    def _add_hand(self, spec: mujoco.MjSpec) -> None:
        cfg, g = self.config, self.gripper
        boxes = {bx.name: bx for bx in g.collision_boxes(g.max_width)}
        pad = {} if cfg.pad_friction is None else {"friction": list(friction_triple(cfg.pad_friction, "pad_friction"))}
        prio = _PAD_PRIORITY if cfg.pad_friction is not None else 0
        base = spec.worldbody.add_body(name="hand/base", mocap=True)
        hand = base.add_body(name="hand", gravcomp=1.0)
        centre = [0.0, 0.0, g.contact_depth]
        for k, axis in enumerate(np.eye(3)):
            hand.add_joint(name=f"hand/{_HAND_JOINTS[k]}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis.tolist())
        for k, axis in enumerate(np.eye(3)):
            hand.add_joint(
                name=f"hand/{_HAND_JOINTS[3 + k]}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis.tolist(), pos=centre
            )
        palm = boxes["palm"]
        hand.add_geom(
            name="hand/palm",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=(np.asarray(palm.extents) / 2).tolist(),
            pos=list(palm.center),
            mass=cfg.hand_mass,
            condim=cfg.condim,
            priority=prio,
            solref=list(cfg.contact_solref),
            solimp=list(cfg.contact_solimp),
            rgba=[0.6, 0.6, 0.65, 1.0],
            **pad,
        )
        for fname, sign in (("finger_1", 1.0), ("finger_2", -1.0)):
            bx = boxes[fname]
            finger = hand.add_body(name=f"hand/{fname}", pos=list(bx.center), gravcomp=1.0)
            finger.add_joint(
                name=f"hand/{fname}",
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=[sign, 0.0, 0.0],
                range=[0.0, g.max_width / 2],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                armature=cfg.finger_armature,
                solref_limit=list(cfg.contact_solref),
                solimp_limit=list(cfg.contact_solimp),
            )
            finger.add_geom(
                name=f"hand/{fname}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=(np.asarray(bx.extents) / 2).tolist(),
                mass=cfg.finger_mass,
                condim=cfg.condim,
                priority=prio,
                solref=list(cfg.contact_solref),
                solimp=list(cfg.contact_solimp),
                rgba=[0.3, 0.3, 0.35, 1.0],
                **pad,
            )
        spec.add_exclude(bodyname1="hand/finger_1", bodyname2="hand/finger_2")

        def servo(joint: str, kp: float, limit: float) -> None:
            act = spec.add_actuator(name=joint, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=kp, dampratio=1.0)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-limit, limit]

        for k, j in enumerate(_HAND_JOINTS):
            if k < 3:
                servo(f"hand/{j}", cfg.arm_stiffness, cfg.arm_force)
            else:
                servo(f"hand/{j}", cfg.arm_rot_stiffness, cfg.arm_torque)
        # Saturates (full grip force) once the set point leads the pad by half the overtravel.
        kp_finger = 2.0 * cfg.grip_force / cfg.close_overtravel
        for fname in ("finger_1", "finger_2"):
            servo(f"hand/{fname}", kp_finger, cfg.grip_force)

    def _index_model(self) -> None:
        m = self.model
        owner = np.full(m.ngeom, -10, dtype=np.int64)  # -10: nothing we track
        owner[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")] = _TABLE
        owner[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hand/palm")] = _PALM
        owner[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hand/finger_1")] = _FINGER_1
        owner[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "hand/finger_2")] = _FINGER_2
        self._obj_body = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in self.object_names], dtype=np.int64
        )
        for i, b in enumerate(self._obj_body):
            owner[m.geom_bodyid == b] = i
        self._geom_owner = owner
        self._hand_qpos = np.array(
            [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hand/{j}")] for j in _HAND_JOINTS]
        )
        self._finger_qpos = np.array(
            [
                m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hand/{f}")]
                for f in ("finger_1", "finger_2")
            ]
        )
        self._mocap = int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hand/base")])
        self._hand_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hand")
        self._chunk_dt = self.config.control_steps * m.opt.timestep

    def _owner_name(self, o: int) -> str:
        return {_TABLE: "the table", _PALM: "palm", _FINGER_1: "finger 1", _FINGER_2: "finger 2"}.get(
            int(o), f"object {int(o)}" if o >= 0 else "?"
        )

    # ------------------------------------------------------------------ targets
    def nearest_objects(self, grasp_poses: Array) -> np.ndarray:
        """``(N,)`` index of the object nearest to each grasp centre (initial scene).

        Distance = distance from the grasp centre (``contact_depth`` along the approach) to the
        object's mesh surface, or 0 when the centre is inside a watertight mesh.
        """
        T = as_float_array(to_numpy(grasp_poses)).astype(np.float64)
        check_pose(T, "grasp_poses", batch_ndim=1)
        centres = T[:, :3, 3] + self.gripper.contact_depth * T[:, :3, 2]
        d = np.empty((len(self.objects), len(T)))
        for i, (o, P) in enumerate(zip(self.objects, self.initial_poses)):
            local = (centres - P[:3, 3]) @ P[:3, :3]  # R^T (c - t)
            _, dist, _ = o.mesh.nearest.on_surface(local)
            if o.mesh.is_watertight:
                dist = np.where(o.mesh.contains(local), 0.0, dist)
            d[i] = dist
        return np.argmin(d, axis=0)

    # ------------------------------------------------------------------ trials
    def run(
        self, grasp_pose: Array, width: float, *, seed: int | np.random.Generator = 0, target: int | None = None
    ) -> TrialResult:
        """Run one trial. See :func:`run_grasp_trial`."""
        T = as_float_array(to_numpy(grasp_pose))
        check_pose(T, "grasp_pose", batch_ndim=0)
        w = np.asarray(width, dtype=np.float64)
        if w.shape != ():
            raise ShapeError(f"width: expected a scalar, got shape {w.shape}")
        return self.run_batch(
            T[None],
            w[None],
            seeds=seed if isinstance(seed, np.random.Generator) else [seed],
            targets=None if target is None else [target],
        ).results[0]

    def run_batch(
        self,
        grasp_poses: Array,
        widths: Array,
        *,
        seeds: int | Sequence[int] | np.random.Generator = 0,
        targets: Sequence[int] | None = None,
        workers: int = 1,
    ) -> TrialBatch:
        """Run one trial per grasp on this scene. See :func:`run_trials`."""
        T, w = self._batch_inputs(grasp_poses, widths)
        n = T.shape[0]
        if isinstance(seeds, np.random.Generator):
            if n != 1:
                raise SimParameterError("seeds: a Generator is accepted for a single trial only; pass integer seeds")
            rngs = [seeds]
            seed_list: list[int | None] = [None]
        else:
            seed_list = list(_seed_list(seeds, n))
            rngs = [np.random.default_rng(s) for s in seed_list]
        if targets is None:
            tgt = self.nearest_objects(T) if n else np.zeros(0, dtype=np.int64)
        else:
            tgt = np.asarray(targets)
            if tgt.shape != (n,) or not np.issubdtype(tgt.dtype, np.integer):
                raise ShapeError(f"targets: expected ({n},) integer object indices, got {tgt.shape} {tgt.dtype}")
            if np.any((tgt < 0) | (tgt >= len(self.objects))):
                raise SimParameterError(f"targets: indices must be in [0, {len(self.objects)}), got {tgt.tolist()}")
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
            raise SimParameterError(f"workers: expected an integer >= 1, got {workers!r}")
        # Draw everything random up front, in grasp order: results do not depend on scheduling.
        jobs = [(*self._plan(T[i], float(w[i]), rngs[i]), int(tgt[i]), seed_list[i]) for i in range(n)]
        t0 = time.perf_counter()
        if workers == 1 or n <= 1:
            results = [self._execute(self._data, *job) for job in jobs]
        else:
            k = min(int(workers), n)
            datas = [self._data] + [mujoco.MjData(self.model) for _ in range(k - 1)]
            slices = [list(range(i, n, k)) for i in range(k)]  # round-robin keeps the load even

            def work(j: int) -> list[TrialResult]:
                return [self._execute(datas[j], *jobs[i]) for i in slices[j]]

            with ThreadPoolExecutor(max_workers=k) as pool:
                parts = list(pool.map(work, range(k)))
            results = [None] * n
            for j, idx in enumerate(slices):
                for i, r in zip(idx, parts[j]):
                    results[i] = r
        return TrialBatch(results=tuple(results), wall_time=time.perf_counter() - t0)

    def rollout_inputs(
        self, grasp_poses: Array, widths: Array, *, seeds: int | Sequence[int] = 0
    ) -> tuple[np.ndarray, np.ndarray]:
        """The trials' complete open-loop schedules as :func:`mujoco.rollout` inputs.

        A rollout of these runs every phase to its end with no checks, so it follows the trial
        step for step (bit for bit, from a zero warm start) up to where the trial would have
        stopped; outcomes still need :meth:`run_batch`. Useful to replay or render trials.

        Returns:
            ``initial_state`` ``(N, nstate)`` (``mjSTATE_FULLPHYSICS``) and ``control``
            ``(N, nstep, nu + 7)`` per physics step, laid out as :data:`ROLLOUT_CONTROL_SPEC`
            (actuator set points, then the mocap position and ``(w, x, y, z)`` quaternion).
        """
        T, w = self._batch_inputs(grasp_poses, widths)
        seed_list = _seed_list(seeds, len(T))
        full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        d = mujoco.MjData(self.model)
        states, controls = [], []
        for Ti, wi, si in zip(T, w, seed_list, strict=True):
            T_exec, _, phases = self._plan(Ti, float(wi), np.random.default_rng(si))
            sp = np.concatenate([p[1] for p in phases]).repeat(self.config.control_steps, axis=0)
            mocap = np.concatenate([T_exec[:3, 3], rotmat_to_quat_wxyz(T_exec[:3, :3])])
            controls.append(np.concatenate([sp, np.tile(mocap, (len(sp), 1))], axis=1))
            self._reset(d, T_exec, phases)
            x0 = np.empty(mujoco.mj_stateSize(self.model, full))
            mujoco.mj_getState(self.model, d, x0, full)
            states.append(x0)
        return np.stack(states), np.stack(controls)

    def _batch_inputs(self, grasp_poses: Array, widths: Array) -> tuple[np.ndarray, np.ndarray]:
        """Validated float64 ``(N, 4, 4)`` poses and ``(N,)`` widths in ``[0, max_width]``."""
        T = as_float_array(to_numpy(grasp_poses))
        check_pose(T, "grasp_poses", batch_ndim=1)
        T = T.astype(np.float64)
        w = np.asarray(to_numpy(widths), dtype=np.float64)
        if w.shape != (T.shape[0],):
            raise ShapeError(f"widths: expected shape ({T.shape[0]},), got {w.shape}")
        check_finite(w, "widths")
        bad = np.flatnonzero((w < 0) | (w > self.gripper.max_width * (1 + 1e-9)))
        if bad.size:
            raise WidthError(
                f"widths: outside [0, {self.gripper.max_width}] for gripper {self.gripper.name!r} at indices "
                f"{format_indices(bad)} (e.g. {w[bad[0]]})"
            )
        return T, w

    def _plan(self, T_grasp: np.ndarray, width: float, rng: np.random.Generator) -> tuple:
        """Executed grasp pose and the set-point schedule ``(phases)`` of one trial."""
        cfg, g = self.config, self.gripper
        T = T_grasp.copy()
        if cfg.pose_noise_translation > 0 or cfg.pose_noise_rotation > 0:
            dt = rng.normal(scale=cfg.pose_noise_translation, size=3) if cfg.pose_noise_translation > 0 else np.zeros(3)
            rv = rng.normal(scale=cfg.pose_noise_rotation, size=3) if cfg.pose_noise_rotation > 0 else np.zeros(3)
            angle = float(np.linalg.norm(rv))
            dR = rotmat_from_axis_angle(rv / angle, angle) if angle > 0 else np.eye(3)
            T_noise = np.eye(4)
            T_noise[:3, :3], T_noise[:3, 3] = dR, dt
            T = T @ T_noise
        R = T[:3, :3]
        open_w = float(trial_opening(cfg, width, g.max_width))
        q_open = (g.max_width - open_w) / 2.0
        q_close = g.max_width / 2.0 + cfg.close_overtravel
        dtc = self._chunk_dt
        phases = []
        # Each phase: (name, (K, 8) set points per control chunk, check); set point
        # = [slides (grasp frame) x3, hinges x3, finger_1, finger_2].
        s0 = np.array([0.0, 0.0, -cfg.pregrasp_offset, 0.0, 0.0, 0.0, q_open, q_open])
        k = _n_chunks(cfg.pregrasp_offset / cfg.approach_speed, dtc)
        a = smoothstep(np.arange(1, k + 1) / k)
        sp = np.tile(s0, (k, 1))
        sp[:, 2] = -cfg.pregrasp_offset * (1.0 - a)
        phases.append(("approach", self._with_dwell(sp), "approach"))
        k = _n_chunks(cfg.close_time, dtc)
        sp = np.tile(sp[-1], (k, 1))
        sp[:, 6:] = q_open + (q_close - q_open) * (np.arange(1, k + 1) / k)[:, None]
        phases.append(("close", self._with_dwell(sp), "contact"))
        k = _n_chunks(cfg.lift_height / cfg.lift_speed, dtc)
        up_local = R.T @ np.array([0.0, 0.0, cfg.lift_height])  # world +z in the grasp frame
        base = sp[-1]
        sp = np.tile(base, (k, 1))
        sp[:, :3] += smoothstep(np.arange(1, k + 1) / k)[:, None] * up_local
        phases.append(("lift", self._with_dwell(sp), "lift"))
        if cfg.shake:
            base = sp[-1]
            per = _n_chunks(1.0 / cfg.shake_frequency, dtc)
            chunks = []
            for _ in range(cfg.shake_cycles):
                axis = rng.normal(size=3)
                axis /= np.linalg.norm(axis)
                phi = rng.uniform(0.0, 2.0 * np.pi)
                shift_local = R.T @ np.array([np.cos(phi), np.sin(phi), 0.0]) * cfg.shake_shift
                wave = np.sin(2.0 * np.pi * np.arange(1, per + 1) / per)[:, None]
                c = np.tile(base, (per, 1))
                c[:, :3] += wave * shift_local
                c[:, 3:6] += wave * cfg.shake_angle * axis  # small-angle rotation about `axis`
                chunks.append(c)
            phases.append(("shake", self._with_dwell(np.concatenate(chunks)), "shake"))
        return (T, width, phases)

    def _with_dwell(self, sp: np.ndarray) -> np.ndarray:
        k = round(self.config.dwell_time / self._chunk_dt)
        return np.concatenate([sp, np.tile(sp[-1], (k, 1))]) if k else sp

    # ------------------------------------------------------------------ execution
    def _contacts(self, data: mujoco.MjData) -> np.ndarray:
        """``(ncon, 2)`` owners of the two geoms of every current contact."""
        n = data.ncon
        if n == 0:
            return np.zeros((0, 2), dtype=np.int64)
        return self._geom_owner[data.contact.geom[:n]]

    def _width(self, data: mujoco.MjData) -> float:
        return float(self.gripper.max_width - data.qpos[self._finger_qpos].sum())

    def _pad_force(self, data: mujoco.MjData, finger: int, target: int) -> float:
        f6 = np.zeros(6)
        total = 0.0
        own = self._contacts(data)
        for c in np.flatnonzero(
            ((own[:, 0] == finger) & (own[:, 1] == target)) | ((own[:, 1] == finger) & (own[:, 0] == target))
        ):
            mujoco.mj_contactForce(self.model, data, int(c), f6)
            total += float(f6[0])
        return total

    def _hold_state(self, data: mujoco.MjData, target: int) -> tuple[bool, bool, bool]:
        """(touches finger 1, touches finger 2, touches the table) for the target."""
        own = self._contacts(data)
        other = np.concatenate([own[own[:, 0] == target, 1], own[own[:, 1] == target, 0]])
        return bool(np.any(other == _FINGER_1)), bool(np.any(other == _FINGER_2)), bool(np.any(other == _TABLE))

    def _reset(self, data: mujoco.MjData, T: np.ndarray, phases: list) -> None:
        """Initial scene, mocap at ``T``, open hand at the pre-grasp pose, at rest; ``mj_forward``."""
        m = self.model
        mujoco.mj_resetData(m, data)
        data.mocap_pos[self._mocap] = T[:3, 3]
        data.mocap_quat[self._mocap] = rotmat_to_quat_wxyz(T[:3, :3])
        data.qpos[self._hand_qpos] = 0.0
        data.qpos[self._hand_qpos[2]] = -self.config.pregrasp_offset
        data.qpos[self._finger_qpos] = phases[0][1][0, 6:]
        data.ctrl[:] = data.qpos[np.concatenate([self._hand_qpos, self._finger_qpos])]
        mujoco.mj_forward(m, data)

    def _execute(
        self,
        data: mujoco.MjData,
        T: np.ndarray,
        width: float,
        phases: list,
        target: int,
        seed: int | None,
    ) -> TrialResult:
        m, cfg = self.model, self.config
        self._reset(data, T, phases)
        z0 = float(data.xipos[self._obj_body[target], 2])
        info: dict[str, Any] = {"width_closed": None, "grip_force": None, "lift": None}

        def finish(outcome: TrialOutcome, detail: str) -> TrialResult:
            mujoco.mj_forward(m, data)  # poses of the final state (mj_step leaves them one step behind)
            hand = np.eye(4)
            hand[:3, :3] = data.xmat[self._hand_body].reshape(3, 3)
            hand[:3, 3] = data.xpos[self._hand_body]
            return TrialResult(
                success=outcome is TrialOutcome.SUCCESS,
                outcome=outcome,
                detail=detail,
                target=target,
                seed=seed,
                grasp_pose=T,
                sim_time=float(data.time),
                object_poses=body_poses(m, data, self.object_names),
                hand_pose=hand,
                width_final=self._width(data),
                **info,
            )

        own = self._contacts(data)
        hit = own[_is_hand(own).any(axis=1)]
        if hit.size:
            return finish(TrialOutcome.COLLISION_PREGRASP, self._hit_detail(hit, "at the pre-grasp pose"))

        bad0 = data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number
        nstep = cfg.control_steps
        for name, setpoints, check in phases:
            for sp in setpoints:
                data.ctrl[:] = sp
                mujoco.mj_step(m, data, nstep=nstep)
                if check == "approach":
                    own = self._contacts(data)
                    hit = own[_is_hand(own).any(axis=1)]
                    if hit.size:
                        return finish(TrialOutcome.COLLISION_APPROACH, self._hit_detail(hit, "while approaching"))
            if data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > bad0 or not np.all(np.isfinite(data.qpos)):
                return finish(TrialOutcome.UNSTABLE, f"MuJoCo reported a bad acceleration during the {name} phase")
            mujoco.mj_forward(m, data)  # contacts and positions of the current state for the checks
            if check == "contact":
                info["width_closed"] = self._width(data)
                t1, t2, _ = self._hold_state(data, target)
                info["grip_force"] = self._pad_force(data, _FINGER_1, target)
                if not (t1 and t2):
                    own = self._contacts(data)
                    touched = sorted(
                        {self._owner_name(o) for row in own[_is_hand(own).any(axis=1)] for o in row if not _is_hand(o)}
                    )
                    what = ", ".join(touched) if touched else "nothing"
                    return finish(
                        TrialOutcome.NO_CONTACT,
                        f"after closing, the target (object {target}) touches finger 1: {t1}, finger 2: {t2}; "
                        f"the fingers touch {what}; opening {info['width_closed']:.4f} m",
                    )
            elif check in ("lift", "shake"):
                t1, t2, on_table = self._hold_state(data, target)
                rise = float(data.xipos[self._obj_body[target], 2]) - z0
                info["lift"] = rise
                need = cfg.min_lift_fraction * cfg.lift_height
                if not (t1 and t2 and not on_table and rise >= need):
                    outcome = TrialOutcome.SLIPPED_LIFT if check == "lift" else TrialOutcome.SLIPPED_SHAKE
                    return finish(
                        outcome,
                        f"after the {name}, the target touches finger 1: {t1}, finger 2: {t2}, the table: "
                        f"{on_table}; its centre of mass rose {rise:.4f} m (need >= {need:.4f} m)",
                    )
        return finish(TrialOutcome.SUCCESS, f"held; the target's centre of mass rose {info['lift']:.4f} m")

    def _hit_detail(self, hit: np.ndarray, when: str) -> str:
        pairs = sorted({" - ".join(self._owner_name(o) for o in sorted(row, reverse=True)) for row in hit})
        return f"hand contact {when}: " + "; ".join(pairs)


# ----------------------------------------------------------------------------- public API


def run_grasp_trial(
    scene_objects: Sequence[SceneObject | tuple],
    grasp_pose: Array,
    width: float,
    *,
    gripper: ParallelJawGripper | None = None,
    seed: int | np.random.Generator = 0,
    target: int | None = None,
    config: TrialConfig | None = None,
    table_size: Sequence[float] | None = None,
    **overrides: Any,
) -> TrialResult:
    """Simulate one grasp: pre-grasp, approach, close, lift (and shake); see the module doc.

    Builds and compiles the scene for this one trial; for many grasps on one scene use
    :func:`run_trials` or :class:`GraspTrialSim`, which compile once.

    Args:
        scene_objects: :class:`SceneObject` s or ``(mesh, T_world_from_obj[, mass[, friction]])``
            tuples; objects rest on the table (top ``z = 0``); concave meshes are split into convex
            parts by :func:`graspkit.sim.convex.convex_parts` unless parts are given.
        grasp_pose: ``(4, 4)`` ``T_world_from_grasp`` in the canonical gripper frame (origin at the
            hand base, ``+z`` approach, ``+x`` closing; contacts at ``contact_depth`` along ``+z``).
        width: contact-to-contact grasp width (m), in ``[0, gripper.max_width]``; used for the
            opening when ``open_margin`` is set.
        gripper: hand geometry (default Franka Panda).
        seed: seed (or a ``numpy.random.Generator``) of the pose noise and shake axes.
        target: index of the object to be grasped; default the object nearest the grasp centre
            (:meth:`GraspTrialSim.nearest_objects`).
        config: :class:`TrialConfig`; keyword ``overrides`` (e.g. ``pregrasp_offset=0.08``,
            ``lift_height=0.15``, ``shake=True``) replace its fields.
        table_size: see :class:`GraspTrialSim`.

    Returns:
        :class:`TrialResult`.

    Raises:
        ShapeError, NonFiniteError, NotARotationError: a bad pose.
        WidthError: ``width`` outside ``[0, max_width]``.
        MeshError, SimParameterError: bad objects or parameters (unknown config field included).
    """
    sim = GraspTrialSim(scene_objects, gripper=gripper, config=config, table_size=table_size, **overrides)
    return sim.run(grasp_pose, width, seed=seed, target=target)


def run_trials(
    scene_objects: Sequence[SceneObject | tuple],
    grasp_poses: Array,
    widths: Array,
    *,
    gripper: ParallelJawGripper | None = None,
    seeds: int | Sequence[int] = 0,
    targets: Sequence[int] | None = None,
    workers: int = 1,
    config: TrialConfig | None = None,
    table_size: Sequence[float] | None = None,
    **overrides: Any,
) -> TrialBatch:
    """Run one trial per grasp on the same scene, compiling the model once.

    Every trial starts from the initial scene (``mj_resetData``): trial ``i`` equals
    ``run_grasp_trial(scene_objects, grasp_poses[i], widths[i], seed=seeds[i], ...)`` exactly.

    Args:
        grasp_poses: ``(N, 4, 4)`` ``T_world_from_grasp``; widths: ``(N,)`` m.
        seeds: per-trial seeds ``(N,)``, or an int ``s`` meaning ``s, s + 1, ..., s + N - 1``.
        targets: ``(N,)`` object indices, default the nearest object per grasp.
        workers: threads, each with its own ``MjData`` (MuJoCo releases the GIL while stepping).
        Others as in :func:`run_grasp_trial`.

    Returns:
        :class:`TrialBatch` in grasp order.
    """
    sim = GraspTrialSim(scene_objects, gripper=gripper, config=config, table_size=table_size, **overrides)
    return sim.run_batch(grasp_poses, widths, seeds=seeds, targets=targets, workers=workers)

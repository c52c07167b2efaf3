"""MonoGraspNet's experimental protocols in simulation, and the ``graspkit evaluate`` app.

Both protocols generate their scenes on the fly with the generator's own pieces
(:mod:`graspkit.data.generate`: object library, MuJoCo settling, table, renderer inputs), render
them (:func:`graspkit.render.render`: path-traced RGB with exact depth / normals / instances, and
:func:`graspkit.render.simulate_sensor_depth`), hand the method only the inputs it consumes
(:func:`observation_batch`), and execute its grasps in MuJoCo (:class:`graspkit.sim.GraspTrialSim`,
every trial from the same initial scene). Each executed grasp also gets the analytic check of
:func:`graspkit.eval.quality.quality_score` (collision, both jaws on one object, force closure over
the ``mu`` sweep) stored next to the physics outcome.

**Single object** (:func:`run_single_protocol`; the paper's "success rate over 15 grasps, object at
3 random positions", familiar / unfamiliar objects x seen / unseen scenes):
for every object of :func:`graspkit.data.objects.object_library` of each object split
(``objects_per_family`` per family) and every style split, the object is placed at ``positions``
random poses (``upright`` with a random yaw, or ``drop``-settled), one view is rendered from a
hemisphere camera looking at it with a style drawn from the split, the method predicts, and its first
``grasps_per_position`` grasps (``select=top``: best first; ``nearest``: nearest to the camera first)
are executed. If the method returns fewer, each missing grasp is a failed trial (outcome
``"missing"``): success rate = successes / (``positions`` x ``grasps_per_position``), 15 by default.
Positions and cameras depend on ``(seed, object, position)`` only, not on the style split, so seen and
unseen scenes are *paired* (same poses and viewpoints, different tables and lights).

**Clutter removal** (:func:`run_clutter_protocol`; 4- and 5-object scenes with at least
``min_challenging`` transparent / reflective objects, ``trials`` rounds per scene, VGN/GIGA's round
rules): the objects of a scene (:func:`graspkit.data.generate.choose_objects`) are settled anew for
each trial round (the same objects re-arranged). Loop: render the current scene from the round's
camera, predict, execute one grasp (``select=nearest``: the grasp whose centre is nearest the camera,
as in the paper; ``top``: the best-scored); on success the lifted object (the trial's target) is
removed; the remaining objects are then let come to rest from where the trial left them (objects that
fell off the table leave the scene and are not counted as removed). A round ends when the table is
cleared, the method returns no grasp, or after ``max_consecutive_failures`` (2) failures in a row.
Completion rate = removed / initial objects.

Determinism: every random draw comes from ``numpy.random.default_rng([seed, crc32(tag)...])`` of the
cell (:func:`cell_rng`), so a cell is a function of the config and its keys, whatever else runs; each
cell's record holds its exact settings (poses, camera, style, seeds).

Frames and units: world = base frame (z up, table top ``z = 0``), metres; camera OpenCV.
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from omegaconf import DictConfig
from pydantic import BaseModel, ConfigDict, Field, NonNegativeInt, PositiveInt, model_validator

from graspkit.config.schema import ComponentConfig
from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import ConfigError, FrameError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.generate import CameraConfig, ConvexConfig, GenerateConfig, RenderConfig
from graspkit.eval.quality import CONTACT_TOL, GRASPNET_MUS, OPENING_MARGIN
from graspkit.progress import progress as progress_bar
from graspkit.sim.grasp_trial import TrialConfig

__all__ = [
    "MISSING",
    "AnalyticConfig",
    "ClutterConfig",
    "EvaluateConfig",
    "Observation",
    "SceneSetup",
    "SingleConfig",
    "cell_rng",
    "evaluate_task",
    "execute_grasps",
    "grasp_order",
    "objective",
    "observation_batch",
    "observe",
    "run_clutter_protocol",
    "run_clutter_round",
    "run_evaluation",
    "run_single_protocol",
    "summarize",
]

MISSING = "missing"
"""Outcome of a trial the method gave no grasp for (counted as a failure)."""

STYLE_SPLITS = ("seen", "unseen")
MATERIALS = ("normal", "reflective", "transparent")
CHALLENGING = ("reflective", "transparent")
_FELL_OFF_DEPTH = 0.02  # m below the table top: an object lower than this fell off


# ============================================================================================ config
class SingleConfig(BaseModel):
    """Single-object protocol (module docstring). ``families`` restricts the library (``None``:
    every family of each split). ``materials``: a list (default all three classes) evaluates every
    object in each listed material its family can take (the same shape at the same poses: rows
    ``"<name> (<material>)"``), so material classes compare shape for shape and every class has a
    row; ``None`` evaluates each library object in the material the library drew for it only (as
    the paper's objects each have one)."""

    model_config = ConfigDict(extra="forbid")
    object_splits: list[Literal["familiar", "unfamiliar"]] = Field(default_factory=lambda: ["familiar", "unfamiliar"])
    style_splits: list[Literal["seen", "unseen"]] = Field(default_factory=lambda: ["seen", "unseen"])
    objects_per_family: PositiveInt = 1
    families: list[str] | None = None
    materials: list[Literal["normal", "reflective", "transparent"]] | None = Field(
        default_factory=lambda: ["normal", "reflective", "transparent"]
    )
    positions: PositiveInt = 3
    grasps_per_position: PositiveInt = 5
    placement: Literal["upright", "drop"] = "upright"
    select: Literal["top", "nearest"] = "top"

    @model_validator(mode="after")
    def _check(self) -> SingleConfig:
        from graspkit.data.objects import families_in_split

        if not self.object_splits or not self.style_splits:
            raise ValueError("object_splits and style_splits must not be empty")
        if self.families is not None:
            known = {f for s in self.object_splits for f in families_in_split(s)}
            bad = [f for f in self.families if f not in known]
            if bad:
                raise ValueError(f"families: {bad} are not in {self.object_splits} (choices: {sorted(known)})")
        return self


class ClutterConfig(BaseModel):
    """Clutter-removal protocol (module docstring); ``resettle_time`` = simulated seconds the
    remaining objects get to come to rest after each attempt."""

    model_config = ConfigDict(extra="forbid")
    sizes: list[PositiveInt] = Field(default_factory=lambda: [4, 5])
    scenes_per_size: NonNegativeInt = 3
    object_split: Literal["familiar", "unfamiliar"] = "familiar"
    style_split: Literal["seen", "unseen"] = "seen"
    min_challenging: NonNegativeInt = 1
    placement: Literal["drop", "upright"] = "drop"
    trials: PositiveInt = 2
    select: Literal["nearest", "top"] = "nearest"
    max_consecutive_failures: PositiveInt = 2
    resettle_time: float = Field(2.0, gt=0.0)

    @model_validator(mode="after")
    def _check(self) -> ClutterConfig:
        if not self.sizes or min(self.sizes) < 2:
            raise ValueError(f"sizes: need clutter scenes of >= 2 objects, got {self.sizes}")
        if self.min_challenging > min(self.sizes):
            raise ValueError(f"min_challenging {self.min_challenging} exceeds the smallest scene {min(self.sizes)}")
        return self


class AnalyticConfig(BaseModel):
    """The analytic check of every executed grasp (:func:`graspkit.eval.quality.quality_score`)."""

    model_config = ConfigDict(extra="forbid")
    enabled: bool = True
    mus: tuple[float, ...] = GRASPNET_MUS
    opening_margin: float = Field(OPENING_MARGIN, ge=0.0)
    pad_rays: tuple[PositiveInt, PositiveInt] = (3, 3)
    contact_tol: float = Field(CONTACT_TOL, ge=0.0)  # pad compliance, m (1e-5: rigid pads)


class EvaluateConfig(BaseModel):
    """``graspkit evaluate`` (``conf/evaluate.yaml``), validated at the entry point.

    Attributes:
        method: registered method (``method`` slot) and its factory options.
        models: ``method name -> model directory``, filling a null ``checkpoint`` / ``model_dir``.
        protocol: ``single``, ``clutter`` or ``both``.
        camera, render, convex, table_size: scene settings as in :class:`GenerateConfig`
            (``render.spp`` small for a CPU; the camera should match the training data's).
        trial: :class:`graspkit.sim.TrialConfig` of every physics trial.
        threads: ``torch.set_num_threads`` (``None``: leave it).
        output_dir: where results go; ``None`` = the Hydra job directory.
    """

    model_config = ConfigDict(extra="forbid")
    method: ComponentConfig
    models: dict[str, str | None] = Field(default_factory=dict)
    protocol: Literal["single", "clutter", "both"] = "both"
    seed: NonNegativeInt = 0
    single: SingleConfig = Field(default_factory=SingleConfig)
    clutter: ClutterConfig = Field(default_factory=ClutterConfig)
    analytic: AnalyticConfig = Field(default_factory=AnalyticConfig)
    trial: TrialConfig = Field(default_factory=TrialConfig)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    render: RenderConfig = Field(default_factory=lambda: RenderConfig(spp=16))
    convex: ConvexConfig = Field(default_factory=ConvexConfig)
    table_size: tuple[float, float] = (0.6, 0.6)
    threads: PositiveInt | None = None
    output_dir: str | None = None
    progress: bool = True

    def model_post_init(self, _: Any) -> None:
        from graspkit.eval.methods import missing_model_error, model_path_option
        from graspkit.registry import get_registry

        self.method.check("method")
        unknown = sorted(set(self.models) - set(get_registry().names("method")))
        if unknown:
            raise ValueError(f"models: {unknown} are not registered methods ({get_registry().names('method')})")
        name = self.method.name
        key = model_path_option(name)
        if key is not None and self.method.options.get(key) is None and self.models.get(name) is None:
            raise ValueError(str(missing_model_error(name, key)))

    def generate_config(self, placement: str, clutter_size: int = 4, min_challenging: int = 0) -> GenerateConfig:
        """The :class:`GenerateConfig` whose scene pieces the protocols reuse."""
        return GenerateConfig(
            seed=self.seed,
            placement=placement,
            table_size=self.table_size,
            camera=self.camera,
            render=self.render,
            convex=self.convex,
            clutter_objects=(clutter_size, clutter_size),
            min_challenging=min_challenging,
            object_split=self.clutter.object_split,
            style_split=self.clutter.style_split,
            progress=False,
        )


# ============================================================================================ scenes
def cell_rng(seed: int, *keys: object) -> np.random.Generator:
    """``default_rng([seed, crc32(str(k)) for k in keys])``: the random stream of one cell."""
    return np.random.default_rng([int(seed), *(zlib.crc32(str(k).encode()) for k in keys)])


def _seed_int(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1))


@dataclass(frozen=True, eq=False)
class SceneSetup:
    """What every observation and trial of a protocol shares.

    Attributes:
        intrinsics: the camera; table: the rendered :class:`graspkit.render.TableGeometry`;
        table_mesh: the same box as a mesh (top ``z = 0``, base frame) for analytic checks;
        gripper, trial, analytic, render, camera: settings.
    """

    intrinsics: CameraIntrinsics
    table: Any
    table_mesh: Any
    gripper: ParallelJawGripper
    trial: TrialConfig
    analytic: AnalyticConfig
    render: RenderConfig
    camera: CameraConfig
    convex: ConvexConfig

    @classmethod
    def from_config(cls, conf: EvaluateConfig) -> SceneSetup:
        from graspkit.data.generate import scene_table, table_mesh

        gen = conf.generate_config("upright")
        table = scene_table(gen)
        return cls(
            intrinsics=conf.camera.intrinsics(),
            table=table,
            table_mesh=table_mesh(table.size_xy, table.thickness),
            gripper=ParallelJawGripper.panda(),
            trial=conf.trial,
            analytic=conf.analytic,
            render=conf.render,
            camera=conf.camera,
            convex=conf.convex,
        )

    def parts(self, obj: Any) -> list[Any]:
        """Convex parts of a placed object (the settling's own decomposition, cached)."""
        from graspkit.sim import convex_parts

        c = self.convex
        return convex_parts(obj.mesh, method=c.method, max_parts=c.max_parts, resolution=c.resolution)


@dataclass(frozen=True, eq=False)
class Observation:
    """One rendered view of a scene.

    Attributes:
        render: :class:`graspkit.render.RenderResult` (RGB, exact depth / normals / instances).
        sensor_depth: ``(H, W)`` float32 simulated sensor depth, m, 0 = no return.
        rgb: ``(H, W, 3)`` uint8 sRGB.
        T_base_from_cam: ``(4, 4)`` OpenCV camera pose.
        objects: the :class:`~graspkit.data.format.PlacedObject` s in view (base frame).
        style: the style name.
    """

    render: Any
    sensor_depth: np.ndarray
    rgb: np.ndarray
    T_base_from_cam: np.ndarray
    objects: tuple[Any, ...]
    style: str


def observe(
    setup: SceneSetup, objects: Sequence[Any], T_base_from_cam: np.ndarray, style: str, seed: int
) -> Observation:
    """Render ``objects`` (PlacedObjects) from ``T_base_from_cam`` with ``style``; the path tracer
    and the sensor simulation both use ``seed``."""
    from graspkit.data.generate import render_objects_of
    from graspkit.render import get_style, render, simulate_sensor_depth

    res = render(
        render_objects_of(objects),
        setup.intrinsics,
        T_base_from_cam,
        get_style(style),
        table=setup.table,
        spp=setup.render.spp,
        seed=int(seed),
        variant=setup.render.variant,
        max_depth=setup.render.max_depth,
    )
    rgb = np.round(np.clip(res.rgb, 0.0, 1.0) * 255.0).astype(np.uint8)
    sensor = simulate_sensor_depth(res, seed=int(seed))
    return Observation(res, sensor, rgb, np.asarray(T_base_from_cam, np.float64), tuple(objects), style)


def observation_batch(
    observations: Sequence[Observation], consumes: Iterable[str], setup: SceneSetup, device: Any = "cpu"
) -> dict[str, Any]:
    """The method batch of ``observations`` holding **only** the consumed inputs
    (:data:`graspkit.eval.methods.INPUTS`) plus ``K``, ``T_base_from_cam``, ``platform_normal``
    (built by :func:`graspkit.infer.app.make_batch`)."""
    from graspkit.eval.methods import INPUTS
    from graspkit.pipeline.inputs import InferenceInput, make_batch

    used = set(consumes)
    bad = sorted(used - set(INPUTS))
    if bad:
        raise ConfigError(f"observation_batch: unknown inputs {bad}; known: {sorted(INPUTS)}")
    inputs, keys = [], {}
    for i, obs in enumerate(observations):
        r = obs.render
        maps: dict[str, np.ndarray] = {}
        if "sensor_depth" in used:
            maps["sensor_depth"] = obs.sensor_depth
        if "gt_depth" in used:
            maps["depth"] = r.depth
        if "gt_normals" in used:
            maps["normals"] = r.normals
            maps["normal_valid"] = np.asarray(r.depth) > 0
        keys.update({k: "method" for k in maps})
        inputs.append(InferenceInput(rgb=obs.rgb, intrinsics=setup.intrinsics, T_base_from_cam=obs.T_base_from_cam,
                                     maps=maps, name=f"observation {i}"))  # fmt: skip
    batch = make_batch(inputs, keys, device=device)
    if "rgb" not in used:
        del batch["image"]
    if "gt_objects" in used:
        batch["objects"] = [list(o.objects) for o in observations]
        batch["object_parts"] = [[setup.parts(p) for p in o.objects] for o in observations]
        batch["obstacles"] = [[(setup.table_mesh, np.eye(4))] for _ in observations]
    return batch


def _camera(setup: SceneSetup, objects: Sequence[Any], rng: np.random.Generator) -> np.ndarray:
    """One hemisphere camera looking at the objects' centroid (xy) at 4 cm height."""
    from graspkit.data.cameras import hemisphere_trajectory

    c = setup.camera
    centre = np.mean([o.T_world_from_obj[:2, 3] for o in objects], axis=0)
    return hemisphere_trajectory(1, rng, target=(float(centre[0]), float(centre[1]), 0.04), radius=c.radius,
                                 elevation_deg=c.elevation_deg, azimuth_span_deg=c.azimuth_span_deg,
                                 target_jitter=c.target_jitter)[0]  # fmt: skip


# ============================================================================================ trials
def _analytic(setup: SceneSetup, objects: Sequence[Any], grasps: GraspSet) -> list[dict[str, Any]]:
    from graspkit.eval.quality import quality_score

    a = setup.analytic
    q = quality_score(
        grasps,
        [(o.mesh, o.T_world_from_obj) for o in objects],
        setup.gripper,
        obstacles=[(setup.table_mesh, np.eye(4))],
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


# ============================================================================================ single object
def run_single_protocol(
    conf: EvaluateConfig, method: Any, setup: SceneSetup | None = None, progress: bool = False
) -> list[dict[str, Any]]:
    """Run the single-object protocol (module docstring); one record per (object, style split,
    position) with its exact cell config, the method's grasp count and the trial records.

    ``setup`` defaults to :meth:`SceneSetup.from_config` of ``conf`` (pass that to share it between
    calls)."""
    from graspkit.data.format import PlacedObject
    from graspkit.data.generate import settle_scene_objects
    from graspkit.data.objects import FAMILIES, object_library
    from graspkit.render import style_names

    setup = setup or SceneSetup.from_config(conf)
    sc = conf.single
    gen = conf.generate_config(sc.placement)
    cells = []
    for split in sc.object_splits:
        base = object_library(split, seed=conf.seed, per_family=sc.objects_per_family)
        if sc.materials is None:
            variants = [[(o.name, o)] for o in base]
        else:  # the same shapes (and poses) in each material their family can take
            libs = {m: object_library(split, seed=conf.seed, per_family=sc.objects_per_family, material=m)
                    for m in sc.materials}  # fmt: skip
            variants = [[(f"{o.name} ({m})", libs[m][k]) for m in sc.materials
                         if FAMILIES[o.family].materials.get(m, 0) > 0] for k, o in enumerate(base)]  # fmt: skip
        for o, objs in zip(base, variants, strict=True):
            if sc.families is None or o.family in sc.families:
                cells += [(split, label, obj, p, style) for p in range(sc.positions) for label, obj in objs
                          for style in sc.style_splits]  # fmt: skip
    records = []
    last: tuple[Any, ...] = (None,)
    for split, label, obj, p, style_split in progress_bar(cells, enabled=progress, desc=f"single ({method.name})"):
        if last[0] != (obj.name, p):  # the same pose and camera for every style split (and material): paired
            [placed] = settle_scene_objects(gen, [obj], cell_rng(conf.seed, "single", obj.name, p, "settle"))
            cam = _camera(setup, [placed], cell_rng(conf.seed, "single", obj.name, p, "camera"))
            last = ((obj.name, p), placed.T_world_from_obj, cam)
        _, T_obj, cam = last
        placed = PlacedObject(obj, T_obj)
        rng = cell_rng(conf.seed, "single", obj.name, p, style_split)
        style = str(rng.choice(style_names(style_split)))
        render_seed, trial_seed = _seed_int(rng), _seed_int(rng)
        obs = observe(setup, [placed], cam, style, render_seed)
        t0 = time.perf_counter()
        [grasps] = method.predict_grasps(observation_batch([obs], method.consumes, setup))
        predict_s = time.perf_counter() - t0
        order = grasp_order(grasps, sc.select, cam, setup.gripper)
        trials, _ = execute_grasps(setup, [placed], grasps, sc.grasps_per_position, order=order, seeds=trial_seed)
        records.append({
            "object": label, "family": obj.family, "material": obj.material, "object_split": split,
            "style_split": style_split, "position": p, "n_predicted": len(grasps), "predict_seconds": predict_s,
            "successes": sum(t["success"] for t in trials), "trials": trials,
            "cell": {
                "library": {"split": split, "seed": conf.seed, "per_family": sc.objects_per_family,
                            "name": obj.name, "material": obj.material},
                "placement": sc.placement, "style": style, "render_seed": render_seed, "trial_seed": trial_seed,
                "T_world_from_obj": placed.T_world_from_obj.tolist(), "T_base_from_cam": cam.tolist(),
                "select": sc.select, "grasps_per_position": sc.grasps_per_position,
            },
        })  # fmt: skip
    return records


# ============================================================================================ clutter
def run_clutter_round(
    conf: EvaluateConfig,
    method: Any,
    objects: Sequence[Any],
    T_base_from_cam: np.ndarray,
    style: str,
    seed: int,
    setup: SceneSetup | None = None,
) -> dict[str, Any]:
    """One clutter-removal round on settled ``objects`` (PlacedObjects); see the module docstring.

    Returns:
        ``{"initial", "removed", "completion", "attempts": [...], "end": reason, "fell_off": [...]}``;
        each attempt records the objects present, the method's grasp count, the executed grasp's
        trial record (with its analytic check) and what happened to the scene.
    """
    from graspkit.data.format import PlacedObject

    setup = setup or SceneSetup.from_config(conf)
    cc = conf.clutter
    rng = np.random.default_rng(seed)
    remaining = list(objects)
    removed, failures, attempts, fell = 0, 0, [], []
    end = ""
    while True:
        if not remaining:
            end = "cleared"
            break
        obs = observe(setup, remaining, T_base_from_cam, style, _seed_int(rng))
        [grasps] = method.predict_grasps(observation_batch([obs], method.consumes, setup))
        present = [o.name for o in remaining]
        if len(grasps) == 0:
            attempts.append({"objects": present, "n_predicted": 0, "trial": None, "result": "no grasp found"})
            end = "no grasp found"
            break
        order = grasp_order(grasps, cc.select, T_base_from_cam, setup.gripper)
        [trial], batch = execute_grasps(setup, remaining, grasps, 1, order=order, seeds=[_seed_int(rng)])
        result = batch.results[0]
        poses = np.asarray(result.object_poses)
        keep = list(range(len(remaining)))
        if trial["success"]:
            removed += 1
            failures = 0
            keep.remove(result.target)
        else:
            failures += 1
        survivors = [remaining[i] for i in keep]
        note = ""
        if survivors:
            settled, note = _resettle(setup, survivors, poses[keep], cc.resettle_time)
            survivors = [PlacedObject(o.model, T) for o, T in zip(survivors, settled, strict=True)]
        gone = [o.name for o in survivors if _fell_off(setup, o, o.T_world_from_obj)]
        fell += gone
        remaining = [o for o in survivors if o.name not in gone]
        attempts.append({"objects": present, "n_predicted": len(grasps), "trial": trial,
                         "result": "removed " + trial["target_name"] if trial["success"] else "failed",
                         "fell_off": gone, "resettle": note or "at rest"})  # fmt: skip
        if failures >= cc.max_consecutive_failures:
            end = f"{failures} consecutive failures"
            break
    n0 = len(objects)
    n_attempts = sum(a["trial"] is not None for a in attempts)
    return {"initial": n0, "removed": removed, "completion": removed / n0, "end": end, "attempts": attempts,
            "fell_off": fell, "successes": removed, "n_attempts": n_attempts}  # fmt: skip


def run_clutter_protocol(
    conf: EvaluateConfig, method: Any, setup: SceneSetup | None = None, progress: bool = False
) -> list[dict[str, Any]]:
    """Run ``trials`` clutter rounds on each of ``scenes_per_size`` scenes per size; one record per
    round with the scene's exact config."""
    from graspkit.data.generate import choose_objects, settle_scene_objects
    from graspkit.render import style_names

    setup = setup or SceneSetup.from_config(conf)
    cc = conf.clutter
    cells = [(n, s, t) for n in cc.sizes for s in range(cc.scenes_per_size) for t in range(cc.trials)]
    records = []
    for n, s, t in progress_bar(cells, enabled=progress, desc=f"clutter ({method.name})"):
        gen = conf.generate_config(cc.placement, clutter_size=n, min_challenging=cc.min_challenging)
        models = choose_objects(gen, cell_rng(conf.seed, "clutter", n, s, "objects"), "clutter")
        rng = cell_rng(conf.seed, "clutter", n, s, t)
        placed = settle_scene_objects(gen, models, rng)
        cam = _camera(setup, placed, rng)
        style = str(rng.choice(style_names(cc.style_split)))
        round_seed = _seed_int(rng)
        out = run_clutter_round(conf, method, placed, cam, style, round_seed, setup)
        out.update({
            "size": n, "scene": s, "round": t,
            "objects": [{"name": o.name, "family": o.model.family, "material": o.material} for o in placed],
            "cell": {"style": style, "style_split": cc.style_split, "object_split": cc.object_split,
                     "placement": cc.placement, "select": cc.select, "round_seed": round_seed,
                     "T_base_from_cam": cam.tolist(),
                     "T_world_from_obj": [o.T_world_from_obj.tolist() for o in placed]},
        })  # fmt: skip
        records.append(out)
    return records


# ============================================================================================ summary


def _rate(successes: int, trials: int) -> dict[str, Any]:
    return {"successes": int(successes), "trials": int(trials), "rate": successes / trials if trials else None}


def summarize(single: Sequence[Mapping[str, Any]], clutter: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The metrics of protocol records (what :mod:`graspkit.eval.report` tabulates).

    Returns:
        ``{"single": {"objects": [...], "groups": {...}}, "clutter": {"groups": {...}},
        "analytic_vs_physics": {...}}``; rates are successes / trials (missing trials included),
        ``None`` where a group is empty. Group keys: ``overall``, ``familiar``, ``unfamiliar``,
        ``seen``, ``unseen``, ``familiar/seen`` ..., ``material/<class>``, ``challenging``
        (reflective + transparent) and ``material/<class>/<style split>``; clutter: one per size
        and ``overall`` with the mean completion rate and the grasp success rate.
    """
    objects: dict[str, dict[str, Any]] = {}
    groups: dict[str, list[int]] = {}

    def add(key: str, s: int, n: int) -> None:
        acc = groups.setdefault(key, [0, 0])
        acc[0] += s
        acc[1] += n

    for r in single:
        s, n = int(r["successes"]), len(r["trials"])
        o = objects.setdefault(r["object"], {"object": r["object"], "family": r["family"], "material": r["material"],
                                             "object_split": r["object_split"], "_acc": {}})  # fmt: skip
        acc = o["_acc"].setdefault(r["style_split"], [0, 0])
        acc[0] += s
        acc[1] += n
        split, style, mat = r["object_split"], r["style_split"], r["material"]
        keys = ["overall", split, style, f"{split}/{style}", f"material/{mat}", f"material/{mat}/{style}"]
        if mat in CHALLENGING:
            keys += ["challenging", f"challenging/{style}"]
        for k in keys:
            add(k, s, n)
    obj_rows = []
    for o in objects.values():
        acc = o.pop("_acc")
        row = dict(o)
        for style in STYLE_SPLITS:
            if style in acc:
                row[style] = _rate(*acc[style])
        row["all"] = _rate(sum(a[0] for a in acc.values()), sum(a[1] for a in acc.values()))
        obj_rows.append(row)
    clutter_groups: dict[str, Any] = {}
    for key in sorted({str(r["size"]) for r in clutter}, key=int) + (["overall"] if clutter else []):
        rs = [r for r in clutter if key == "overall" or str(r["size"]) == key]
        n_att = sum(int(r["n_attempts"]) for r in rs)
        succ = sum(int(r["successes"]) for r in rs)
        clutter_groups[key] = {
            "rounds": len(rs),
            "removed": sum(int(r["removed"]) for r in rs),
            "initial": sum(int(r["initial"]) for r in rs),
            "completion_rate": float(np.mean([r["completion"] for r in rs])),
            "attempts": n_att,
            "grasp_success_rate": succ / n_att if n_att else None,
            "ends": {e: sum(r["end"] == e for r in rs) for e in sorted({r["end"] for r in rs})},
        }
    return {
        "single": {"objects": obj_rows, "groups": {k: _rate(*v) for k, v in groups.items()}},
        "clutter": {"groups": clutter_groups},
        "analytic_vs_physics": analytic_agreement(single, clutter),
    }


def analytic_agreement(single: Sequence[Mapping[str, Any]], clutter: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Counts of executed grasps by (analytic force closure, physics success); missing trials and
    grasps without an analytic check are not counted."""
    trials = [t for r in single for t in r["trials"]]
    trials += [a["trial"] for r in clutter for a in r["attempts"] if a.get("trial") is not None]
    c = {"both": 0, "physics_only": 0, "analytic_only": 0, "neither": 0}
    for t in trials:
        if t["analytic"] is None:
            continue
        fc, ok = t["analytic"]["force_closure"], t["success"]
        c["both" if fc and ok else "physics_only" if ok else "analytic_only" if fc else "neither"] += 1
    n = sum(c.values())
    return {**c, "checked": n, "agreement": (c["both"] + c["neither"]) / n if n else None}


# ============================================================================================ app
def run_evaluation(
    conf: EvaluateConfig, method: Any, output_dir: str | Path | None = None, overrides: Sequence[str] = ()
) -> dict[str, Any]:
    """Run the configured protocols with ``method``; write ``results.json`` (summary under
    ``metrics``, every record, the config and the method) and the report files
    (:func:`graspkit.eval.report.write_report`) into ``output_dir`` when given."""
    from graspkit import __version__

    setup = SceneSetup.from_config(conf)
    t0 = time.perf_counter()
    single = run_single_protocol(conf, method, setup, conf.progress) if conf.protocol in ("single", "both") else []
    t1 = time.perf_counter()
    clutter = run_clutter_protocol(conf, method, setup, conf.progress) if conf.protocol in ("clutter", "both") else []
    t2 = time.perf_counter()
    results = {
        "format": "graspkit-evaluate",
        "version": 1,
        "graspkit_version": __version__,
        "method": method.describe(),
        "overrides": list(overrides),
        "config": conf.model_dump(mode="json"),
        "seconds": {"single": t1 - t0, "clutter": t2 - t1},
        "metrics": summarize(single, clutter),
        "single": single,
        "clutter": clutter,
    }
    if output_dir is not None:
        from graspkit.eval.report import write_report
        from graspkit.io import atomic_write_json

        out = Path(output_dir)
        atomic_write_json(out / "results.json", _jsonable(results))
        write_report(results, out)
    return results


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def objective(metrics: Mapping[str, Any]) -> float:
    """The number the app returns (for sweepers): the overall single-object success rate, else the
    clutter completion rate, else ``nan``."""
    s = metrics["single"]["groups"].get("overall", {}).get("rate")
    if s is not None:
        return float(s)
    c = metrics["clutter"]["groups"].get("overall", {}).get("completion_rate")
    return float(c) if c is not None else float("nan")


def evaluate_task(cfg: DictConfig | Mapping[str, Any]) -> float:
    """The ``graspkit evaluate`` Hydra task: validate (:class:`EvaluateConfig`), build the method,
    run the protocols, write ``results.json`` / ``results.md`` / ``results.csv`` / ``results.png``
    to ``output_dir`` (default the Hydra job directory), print the table.

    Returns:
        :func:`objective` of the metrics.

    Raises:
        ConfigError: an invalid config (every problem with its key path), a learned method
            without a model (naming the command that makes one), or no output directory.
        FrameError: a grasp not in the base frame (see ``Raises`` of :func:`execute_grasps`).
    """
    from graspkit.config import validate_config
    from graspkit.config.hydra import hydra_overrides, job_output_dir
    from graspkit.eval.methods import build_method
    from graspkit.eval.report import format_results_markdown

    conf = validate_config(EvaluateConfig, cfg)
    out = job_output_dir(conf.output_dir, "output_dir")
    if conf.threads is not None:
        import torch

        torch.set_num_threads(conf.threads)
    method = build_method(conf.method.name, conf.method.options, conf.models)
    results = run_evaluation(conf, method, out, overrides=hydra_overrides())
    print(format_results_markdown(results))
    print(f"\nwrote {out / 'results.json'} (+ results.md, results.csv, results.png)")
    return objective(results["metrics"])


def main(args: list[str] | None = None) -> Any:
    """``python -m graspkit.eval.protocols [overrides] [-m]``: :func:`evaluate_task` under
    ``hydra.main`` with ``conf/evaluate.yaml``."""
    import sys

    from graspkit.config.hydra import run_hydra_app

    return run_hydra_app("evaluate", evaluate_task, sys.argv[1:] if args is None else args)


if __name__ == "__main__":  # pragma: no cover
    main()

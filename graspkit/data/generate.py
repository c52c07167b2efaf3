"""Synthetic MonoGraspNet-style scenes: objects -> physics settling -> grasp labels -> renders.

One scene, following the labelling procedure of the MonoGraspNet paper (Zhai et al., ICRA 2023, "Labels"):

1. objects from the parametric library (:mod:`graspkit.data.objects`) of the configured split;
   a clutter scene of 4-5 objects holds at least ``min_challenging`` photometrically
   challenging (transparent or reflective) ones;
2. placed on the table (world = base frame, z up, table top z = 0) by MuJoCo settling
   (:func:`graspkit.sim.settle_objects`, convex decompositions for concave shapes);
3. antipodal grasps sampled per object mesh in the object frame (friction cone ``mu``,
   ``n_rotations`` approaches about the contact axis over the arc that does not come up through
   the table (``max_approach_up_deg``), self-collision rejected), placed in the scene through the
   object poses and collision-checked against the table and every other object with the
   gripper's collision geometry (python-fcl); every collision-free grasp is then executed in
   MuJoCo on its object alone at its scene pose (:func:`graspkit.sim.verify_grasps`: approach,
   close, lift, shake; the object's mass from :func:`graspkit.data.objects.physical_properties`)
   and its outcome stored (``trial_outcome``, 0 = verified);
4. a camera trajectory on a hemisphere around the table; per view a Mitsuba render (RGB,
   ground-truth depth, normals, instance ids), a simulated sensor depth, and the visible
   keypoints of the collision-free grasps (nearest GT-depth point to the visible contact P1,
   reprojected; correspondences kept);
5. written atomically in format version 2 (:mod:`graspkit.data.format`).

Everything is a deterministic function of ``(config, scene_id)``: the scene's random stream is
``numpy.random.default_rng([seed, scene_id])``, independent of sharding and worker count.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import trimesh
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    field_validator,
    model_validator,
)

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import ConfigError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.cameras import hemisphere_trajectory
from graspkit.data.format import (
    PlacedObject,
    SceneData,
    SceneGrasps,
    StyleInfo,
    ViewData,
    ViewKeypoints,
    check_scene,
    clean_stale_temporaries,
    scene_dirname,
    scene_path,
    write_scene,
)
from graspkit.data.labels import collision_free_mask, place_grasps, sample_antipodal_grasps, visible_keypoints
from graspkit.data.objects import (
    FAMILIES,
    ObjectModel,
    families_in_split,
    make_object,
    physical_properties,
    stretch_height,
)
from graspkit.sim.grasp_trial import TrialConfig
from graspkit.sim.verify import VERIFY_TRIAL

CHALLENGING = ("transparent", "reflective")

HEIGHT_SCALE_STREAM = 0x4E16
"""Third seed word of a scene's height-stretch stream, ``default_rng([seed, scene_id, HEIGHT_SCALE_STREAM])``
(``height_scale``): its own stream, so a stretched root has the objects, placements' draws, styles and
cameras of the unstretched one."""

RANDOM_STYLE_STREAM = 0x5717
"""Third seed word of a scene's random-style stream, ``default_rng([seed, scene_id, RANDOM_STYLE_STREAM])``
(``styles=random``): kept apart from the scene's own stream ``default_rng([seed, scene_id])``."""


def random_style_name(seed: int, scene_id: int) -> str:
    """The manifest's style name of scene ``scene_id`` generated with ``styles=random`` and ``seed``."""
    return f"random/{seed}/{scene_id}"


class CameraConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    width: PositiveInt = 320
    height: PositiveInt = 240
    fov_y_deg: float = Field(50.0, gt=1.0, lt=170.0)
    radius: tuple[float, float] = (0.45, 0.6)
    elevation_deg: tuple[float, float] = (35.0, 70.0)
    azimuth_span_deg: float = 120.0
    target_jitter: float = Field(0.02, ge=0.0)

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_fov(self.width, self.height, self.fov_y_deg)


class RenderConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    spp: PositiveInt = 32
    variant: str = Field("auto", validate_default=True)  # auto: llvm_ad_rgb where it runs, else scalar_rgb
    max_depth: PositiveInt = 10

    @field_validator("variant")
    @classmethod
    def _resolve_variant(cls, v: str) -> str:  # datasets record the variant that rendered, never "auto"
        from graspkit.render.variants import resolve_variant

        return resolve_variant(v)


class GraspLabelConfig(BaseModel):
    """Grasp labelling (step 3 of the module docstring).

    Attributes:
        n_samples, mu, n_rotations, opening_margin: antipodal sampling per object
            (:func:`graspkit.data.labels.sample_antipodal_grasps`).
        max_approach_up_deg: approaches tilted upwards by more than this (degrees) are not sampled
            (they come through the table); ``None`` samples all round the contact axis (format
            version 1's labeller).
        table_clearance: m; sample approaches only where the open hand stays this far above the
            table top at the grasp pose (``table_height`` of
            :func:`graspkit.data.labels.sample_antipodal_grasps`; needs ``max_approach_up_deg``):
            up to ``n_rotations`` approaches per contact pair, drawn where the scene's table check
            can pass. The 3 mm default covers the hand's sag in its servo and the pads'
            compliance (``benchmarks/label_verification.py``, 6 scenes, 180 executed grasps:
            "collision on approach" in 29 % with 0 mm, 9 % with 2 mm, 6 % with 3 mm, 3 % with
            5 mm) without starving thin objects lying down (a 35 mm toothpaste tube keeps 43
            grasps of 300 samples at 3 mm, 6 at 5 mm). ``None`` is the labeller of 2026-12-21
            (every approach of the arc, most of them rejected by the table check).
        verify: execute every collision-free grasp in MuJoCo (``trial_outcome``); ``False`` stores
            ``-1`` (not executed) for all, as version 1 had no physics check.
        verify_trial: the verification trial (:class:`graspkit.sim.TrialConfig`; default
            :data:`graspkit.sim.VERIFY_TRIAL`: the evaluation's trial plus shaking).
        verify_max_per_object: execute at most this many collision-free grasps per object, spread
            evenly over the object's collision-free set in sampling order (deterministic); the
            others keep ``trial_outcome = -1`` (not executed), so ``labels="verified"`` leaves
            them out. ``None`` (default) executes all. A budget knob for large training sets:
            verification costs ~50 ms CPU per grasp against ~1 s per rendered view.
        keypoint_max_distance: m, see :func:`graspkit.data.labels.visible_keypoints`.
    """

    model_config = ConfigDict(extra="forbid")
    n_samples: PositiveInt = 300
    mu: float = Field(0.5, ge=0.0)
    n_rotations: PositiveInt = 8
    opening_margin: float = Field(0.01, ge=0.0, description="extra opening over the width for collision checks, m")
    max_approach_up_deg: float | None = Field(0.0, ge=0.0, le=90.0)
    table_clearance: float | None = Field(0.003, ge=0.0, description="m")
    verify: bool = True
    verify_trial: TrialConfig = Field(default_factory=lambda: VERIFY_TRIAL)
    verify_max_per_object: PositiveInt | None = None
    keypoint_max_distance: float = Field(0.005, gt=0.0, description="m")


class ConvexConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    method: Literal["vhacd", "coacd", "hull"] = "vhacd"
    max_parts: PositiveInt = 8
    resolution: PositiveInt = 20000


class GenerateConfig(BaseModel):
    """``graspkit generate``: what to make and where (validated at the entry point)."""

    model_config = ConfigDict(extra="forbid")
    output_dir: str = "data/scenes"
    n_scenes: PositiveInt = 4
    first_scene: NonNegativeInt = 0
    seed: int = 0
    object_split: Literal["familiar", "unfamiliar"] = "familiar"
    style_split: Literal["seen", "unseen"] = "seen"
    styles: Literal["named", "random"] = Field(
        "named",
        description="named: one of the split's named styles per scene; random: a domain-randomised style per scene "
        "(graspkit.render.random_style, seen split only)",
    )
    layout: Literal["single", "clutter", "mixed"] = "mixed"
    clutter_fraction: float = Field(0.5, ge=0.0, le=1.0, description="P(clutter) when layout=mixed")
    clutter_objects: tuple[PositiveInt, PositiveInt] = (4, 5)
    min_challenging: NonNegativeInt = 1
    placement: Literal["drop", "upright"] = "drop"
    procedural_fraction: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="P(an object is drawn from the training-only procedural families, split procedural: random "
        "lathe, prism and two-part shapes) instead of object_split's families; 0 draws exactly what it did before",
    )
    height_scale: tuple[PositiveFloat, PositiveFloat] = Field(
        (1.0, 1.0),
        description="[lo, hi]: every object is stretched along its vertical axis by a factor drawn uniformly "
        "from this range (graspkit.data.objects.stretch_height), before settling and labelling: taller "
        "shapes of the same families; (1, 1) leaves them as sampled",
    )
    settle_max_time: PositiveFloat | None = Field(
        None,
        description="simulated seconds an attempt may take to come to rest (graspkit.sim.settle_objects' max_time); "
        "null: the placement's default (drop 5 s, upright 1 s)",
    )
    views: PositiveInt = 3
    table_size: tuple[float, float] = (0.6, 0.6)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    render: RenderConfig = Field(default_factory=RenderConfig)
    grasps: GraspLabelConfig = Field(default_factory=GraspLabelConfig)
    convex: ConvexConfig = Field(default_factory=ConvexConfig)
    shard_index: NonNegativeInt = 0
    num_shards: PositiveInt = 1
    workers: PositiveInt = 1
    progress: bool = True
    verify: bool = Field(
        False,
        description="on resume, check every file's sha256 of each finished scene, not only sizes and the manifest",
    )

    @model_validator(mode="after")
    def _check(self) -> GenerateConfig:
        if self.styles == "random" and self.style_split != "seen":
            raise ValueError(
                "styles=random draws training styles (split seen); the unseen split is the named held-out styles: "
                "use styles=named with style_split=unseen"
            )
        if self.shard_index >= self.num_shards:
            raise ValueError(f"shard_index {self.shard_index} must be < num_shards {self.num_shards}")
        if self.height_scale[0] > self.height_scale[1]:
            raise ValueError(f"height_scale: need lo <= hi, got {list(self.height_scale)}")
        lo, hi = self.clutter_objects
        if lo > hi or lo < 2:
            raise ValueError(f"clutter_objects: need 2 <= min <= max, got {self.clutter_objects}")
        if self.min_challenging > lo:
            raise ValueError(f"min_challenging {self.min_challenging} exceeds the smallest clutter size {lo}")
        return self

    def scene_ids(self) -> list[int]:
        """This shard's scene ids: ``first_scene + i`` for ``i % num_shards == shard_index``."""
        return [self.first_scene + i for i in range(self.n_scenes) if i % self.num_shards == self.shard_index]


# ----------------------------------------------------------------------------- objects
def choose_objects(cfg: GenerateConfig, rng: np.random.Generator, layout: str) -> list[ObjectModel]:
    """Objects of a scene: one for ``single``; ``clutter_objects`` for clutter with at least
    ``min_challenging`` transparent/reflective ones (forcing a challenging material on an
    object of a family that can take it when the draw gave too few).

    Families are drawn uniformly from ``cfg.object_split``'s (distinct ones while there are
    enough). With ``cfg.procedural_fraction = q > 0`` the procedural families
    (:func:`~graspkit.data.objects.families_in_split` ``("procedural")``) join the draw: each
    pick is one of them with probability ``q`` (uniform among them), else one of the split's; with
    ``q = 0`` the draw is exactly the one without them."""
    families = families_in_split(cfg.object_split)
    n = 1 if layout == "single" else int(rng.integers(cfg.clutter_objects[0], cfg.clutter_objects[1] + 1))
    weights = None  # uniform; passed as None so that q = 0 consumes the stream exactly as before
    if (q := cfg.procedural_fraction) > 0.0:
        procedural = families_in_split("procedural")
        weights = np.r_[np.full(len(families), (1 - q) / len(families)), np.full(len(procedural), q / len(procedural))]
        families = families + procedural
    drawable = len(families) if weights is None else int(np.count_nonzero(weights))
    picks = [str(f) for f in rng.choice(families, size=n, replace=n > drawable, p=weights)]
    objects = [make_object(f, rng, index=k) for k, f in enumerate(picks)]
    if layout == "clutter":
        need = cfg.min_challenging - sum(o.material in CHALLENGING for o in objects)
        capable = [
            k
            for k, o in enumerate(objects)
            if o.material not in CHALLENGING and any(FAMILIES[o.family].materials.get(m, 0) > 0 for m in CHALLENGING)
        ]
        if need > len(capable):
            fams = [f for f in families if any(FAMILIES[f].materials.get(m, 0) > 0 for m in CHALLENGING)]
            for k in [k for k, o in enumerate(objects) if o.material not in CHALLENGING][: need - len(capable)]:
                objects[k] = make_object(str(rng.choice(fams)), rng, index=k)
            capable = [
                k
                for k, o in enumerate(objects)
                if o.material not in CHALLENGING
                and any(FAMILIES[o.family].materials.get(m, 0) > 0 for m in CHALLENGING)
            ]
        for k in capable[: max(need, 0)]:
            o = objects[k]
            mats = [m for m in CHALLENGING if FAMILIES[o.family].materials.get(m, 0) > 0]
            objects[k] = make_object(
                o.family, np.random.default_rng(o.params.get("seed", k)), material=mats[0], index=k
            )
    return objects


def stretch_objects(cfg: GenerateConfig, scene_id: int, models: Sequence[ObjectModel]) -> list[ObjectModel]:
    """The scene's objects stretched vertically by ``cfg.height_scale`` (one uniform draw per object).

    The factors come from the scene's own stream ``default_rng([cfg.seed, scene_id,
    HEIGHT_SCALE_STREAM])``, so the rest of the scene draws what it would unstretched. With the
    default ``(1, 1)`` nothing is drawn and the objects are returned as they are.
    """
    lo, hi = cfg.height_scale
    if lo == 1.0 and hi == 1.0:
        return list(models)
    factors = np.random.default_rng([cfg.seed, scene_id, HEIGHT_SCALE_STREAM]).uniform(lo, hi, size=len(models))
    return [stretch_height(m, float(f)) for m, f in zip(models, factors, strict=True)]


def table_mesh(size_xy: Sequence[float], thickness: float = 0.04) -> trimesh.Trimesh:
    """The table as a box whose top face is ``z = 0`` (world frame)."""
    box = trimesh.creation.box(extents=(size_xy[0], size_xy[1], thickness))
    box.apply_translation((0.0, 0.0, -thickness / 2.0))
    return box


# ----------------------------------------------------------------------------- grasps
def scene_grasps(
    objects: Sequence[PlacedObject],
    gripper: ParallelJawGripper,
    cfg: GraspLabelConfig,
    table: trimesh.Trimesh,
    rng: np.random.Generator,
) -> tuple[GraspSet, np.ndarray, np.ndarray]:
    """All objects' antipodal grasps in the world frame, their object index and whether they are
    collision-free against the table and the *other* objects (self-collision is rejected while
    sampling). Returns ``(grasps, object_index (G,), collision_free (G,))``."""
    sets, index, free = [], [], []
    eye = np.eye(4)
    for k, obj in enumerate(objects):
        up = height = None
        if cfg.max_approach_up_deg is not None:  # world +z in the object frame
            T = np.asarray(obj.T_world_from_obj, dtype=np.float64)
            up = T[2, :3]
            if cfg.table_clearance is not None:  # the table top, world z = 0: up . p_obj + T[2, 3] = 0
                height = -float(T[2, 3]) + cfg.table_clearance
        g_obj = sample_antipodal_grasps(
            obj.mesh,
            gripper,
            n_samples=cfg.n_samples,
            rng=rng,
            mu=cfg.mu,
            n_rotations=cfg.n_rotations,
            opening_margin=cfg.opening_margin,
            up=up,
            max_approach_up=0.0 if up is None else float(np.radians(cfg.max_approach_up_deg)),
            table_height=height,
        )
        g = place_grasps(g_obj, obj.T_world_from_obj)
        if len(g) == 0:
            continue
        obstacles = [(table, eye)] + [(o.mesh, o.T_world_from_obj) for j, o in enumerate(objects) if j != k]
        opening = np.minimum(g.widths + cfg.opening_margin, gripper.max_width)
        sets.append(g)
        index.append(np.full(len(g), k, dtype=np.int32))
        free.append(collision_free_mask(g, obstacles, gripper, opening=opening))
    if not sets:
        empty = GraspSet(np.zeros((0, 4, 4)), np.zeros(0), "base", contacts=np.zeros((0, 2, 3)), gripper=gripper)
        return empty, np.zeros(0, np.int32), np.zeros(0, bool)
    return GraspSet.concatenate(sets), np.concatenate(index), np.concatenate(free)


def verify_scene_grasps(
    objects: Sequence[PlacedObject],
    grasps: GraspSet,
    object_index: np.ndarray,
    collision_free: np.ndarray,
    cfg: GraspLabelConfig,
    parts: Sequence[Sequence[trimesh.Trimesh]],
    table_size: Sequence[float],
    seed: int,
) -> np.ndarray:
    """Physics outcome of every collision-free grasp on its object alone at its scene pose.

    Args:
        objects: the scene's placed objects; grasps: ``G`` base-frame grasps; object_index,
            collision_free: ``(G,)`` as from :func:`scene_grasps`.
        parts: convex parts per object (the settling's own); table_size: the trial table (m).
        seed: trial seeds are ``seed + g`` for grasp ``g`` (its index in the scene).

    Returns:
        ``(G,)`` int8 ``trial_outcome`` codes (:data:`graspkit.data.format.TRIAL_OUTCOMES`);
        ``-1`` where not collision-free or when ``cfg.verify`` is off.
    """
    from graspkit.data.format import NOT_EXECUTED
    from graspkit.sim import verify_grasps

    out = np.full(len(grasps), NOT_EXECUTED, dtype=np.int8)
    if not cfg.verify or not len(grasps):
        return out
    poses, widths = np.asarray(grasps.poses), np.asarray(grasps.widths)
    for k, obj in enumerate(objects):
        idx = np.flatnonzero(collision_free & (object_index == k))
        if cfg.verify_max_per_object is not None and idx.size > cfg.verify_max_per_object:
            idx = idx[evenly_spread(idx.size, cfg.verify_max_per_object)]
        if idx.size:  # grasp g's seed is seed + g, whatever else the scene holds
            out[idx] = verify_grasps(
                obj.mesh, obj.T_world_from_obj, poses[idx], widths[idx], parts=parts[k],
                mass=physical_properties(obj.model).mass, config=cfg.verify_trial, seeds=[seed + int(i) for i in idx],
                table_size=table_size,
            )  # fmt: skip
    return out


def evenly_spread(n: int, k: int) -> np.ndarray:
    """``min(k, n)`` distinct indices into ``range(n)`` spread evenly, first and last included
    (``k = 1``: ``[0]``); sorted, int64."""
    if n <= 0 or k <= 0:
        return np.zeros(0, dtype=np.int64)
    if k >= n:
        return np.arange(n, dtype=np.int64)
    if k == 1:
        return np.zeros(1, dtype=np.int64)
    return np.round(np.arange(k) * ((n - 1) / (k - 1))).astype(np.int64)


# ----------------------------------------------------------------------------- scene pieces
def scene_parts(cfg: GenerateConfig, models: Sequence[ObjectModel]) -> list[list[trimesh.Trimesh]]:
    """Convex parts of each model (``cfg.convex``; cached by :func:`graspkit.sim.convex_parts`)."""
    from graspkit.sim import convex_parts

    c = cfg.convex
    return [convex_parts(m.mesh, method=c.method, max_parts=c.max_parts, resolution=c.resolution) for m in models]


def settle_scene_objects(
    cfg: GenerateConfig, models: Sequence[ObjectModel], rng: np.random.Generator
) -> list[PlacedObject]:
    """Place ``models`` on the table by MuJoCo settling (convex parts per ``cfg.convex``)."""
    from graspkit.sim import settle_objects

    parts = scene_parts(cfg, models)
    masses = [physical_properties(m).mass for m in models]
    poses = settle_objects(
        [m.mesh for m in models],
        rng,
        mode=cfg.placement,
        table_size=cfg.table_size,
        parts=parts,
        masses=masses,
        max_time=cfg.settle_max_time,
    )
    return [PlacedObject(m, np.asarray(T, dtype=np.float64)) for m, T in zip(models, poses, strict=True)]


def scene_table(cfg: GenerateConfig) -> Any:
    """The rendered table box (at least 1.2 x 0.8 m so the background is table, not sky)."""
    from graspkit.render import TableGeometry

    return TableGeometry(size_xy=(max(1.2, cfg.table_size[0]), max(0.8, cfg.table_size[1])))


def render_objects_of(placed: Sequence[PlacedObject]) -> list[Any]:
    """Renderer inputs of placed objects (mesh, pose, material class, colour)."""
    from graspkit.render import RenderObject

    return [
        RenderObject(
            mesh=o.mesh, T_world_from_obj=o.T_world_from_obj, material=o.material, rgb=np.asarray(o.model.color)
        )
        for o in placed
    ]


# ----------------------------------------------------------------------------- one scene
def generate_scene(cfg: GenerateConfig, scene_id: int, stats: dict[str, float] | None = None) -> SceneData:
    """Build scene ``scene_id`` in memory (deterministic for ``(cfg, scene_id)``).

    Args:
        stats: if given, filled with per-stage wall seconds (``objects``, ``settle``, ``labels``,
            ``verify``, ``render``, ``sensor``, ``keypoints``) and counts (``n_grasps``, ``n_collision_free``,
            ``n_verified``, ``n_frames``, ``n_keypoints``) for benchmarks.
    """
    clock = _Clock(stats)
    from graspkit import __version__
    from graspkit.render import get_style, random_style, render, simulate_sensor_depth, style_names

    rng = np.random.default_rng([cfg.seed, scene_id])
    gripper = ParallelJawGripper.panda()
    layout = cfg.layout
    if layout == "mixed":
        layout = "clutter" if rng.random() < cfg.clutter_fraction else "single"
    models = choose_objects(cfg, rng, layout)
    models = stretch_objects(cfg, scene_id, models)
    clock.lap("objects")
    placed = settle_scene_objects(cfg, models, rng)
    clock.lap("settle")
    style_name = str(rng.choice(style_names(cfg.style_split)))  # drawn either way: the scene's stream is unchanged
    if cfg.styles == "random":  # its own stream, so objects, labels and cameras are those of styles=named
        style_name = random_style_name(cfg.seed, scene_id)
        style = random_style(np.random.default_rng([cfg.seed, scene_id, RANDOM_STYLE_STREAM]), name=style_name)
    else:
        style = get_style(style_name)

    table_geom = scene_table(cfg)
    table = table_mesh(table_geom.size_xy, table_geom.thickness)
    grasps, object_index, collision_free = scene_grasps(placed, gripper, cfg.grasps, table, rng)
    clock.lap("labels")
    clock.count("n_grasps", len(grasps))
    clock.count("n_collision_free", int(collision_free.sum()))
    verify_seed = int(rng.integers(0, 2**30))  # drawn whether or not verification runs: same scene either way
    parts = scene_parts(cfg, models)
    trial_outcome = verify_scene_grasps(
        placed, grasps, object_index, collision_free, cfg.grasps, parts, table_geom.size_xy, verify_seed
    )
    clock.lap("verify")
    clock.count("n_verified", int((trial_outcome == 0).sum()))

    K = cfg.camera.intrinsics()
    cams = hemisphere_trajectory(
        cfg.views,
        rng,
        radius=cfg.camera.radius,
        elevation_deg=cfg.camera.elevation_deg,
        azimuth_span_deg=cfg.camera.azimuth_span_deg,
        target_jitter=cfg.camera.target_jitter,
    )
    render_objects = render_objects_of(placed)
    free_idx = np.flatnonzero(collision_free)
    free_grasps = grasps.subset(free_idx)
    views = []
    for T_world_from_cam in cams:
        view_seed = int(rng.integers(0, 2**31 - 1))
        res = render(
            render_objects,
            K,
            T_world_from_cam,
            style,
            table=table_geom,
            spp=cfg.render.spp,
            seed=view_seed,
            variant=cfg.render.variant,
            max_depth=cfg.render.max_depth,
        )
        clock.lap("render")
        clock.count("n_frames", 1)
        sensor = simulate_sensor_depth(res, seed=view_seed)
        clock.lap("sensor")
        g_cam = free_grasps.transformed(se3.pose_inverse(T_world_from_cam), "camera")
        kp = visible_keypoints(
            g_cam,
            res.depth,
            K,
            instance=res.instance,
            object_ids=object_index[free_idx] + 1,
            max_distance=cfg.grasps.keypoint_max_distance,
        )
        clock.lap("keypoints")
        clock.count("n_keypoints", int(kp.valid.sum()))
        views.append(
            ViewData(
                T_world_from_cam=T_world_from_cam,
                rgb=np.round(np.clip(res.rgb, 0.0, 1.0) * 255.0).astype(np.uint8),
                depth=res.depth,
                normals=res.normals,
                sensor_depth=sensor,
                instance=res.instance,
                keypoints=ViewKeypoints.from_arrays(
                    pixels=kp.pixels,
                    grasp_index=free_idx[kp.grasp_index],
                    poses_cam=kp.grasps.poses[kp.grasp_index],
                    widths=kp.grasps.widths[kp.grasp_index],
                    distance=kp.distance,
                    valid=kp.valid,
                ),
            )
        )
    return SceneData(
        seed=cfg.seed,
        object_split=cfg.object_split,
        style=StyleInfo(name=style_name, split=cfg.style_split),
        layout=layout,
        intrinsics=K,
        objects=placed,
        grasps=SceneGrasps.from_grasp_set(grasps, object_index, collision_free, trial_outcome),
        views=views,
        gripper=gripper,
        platform_normal=np.array([0.0, 0.0, 1.0]),
        render=cfg.render.model_dump(),
        generator_config={"graspkit_version": __version__, "config": cfg.model_dump(mode="json")},
    )


class _Clock:
    """Accumulates per-stage wall time and counts into an optional dict."""

    def __init__(self, stats: dict[str, float] | None) -> None:
        self.stats = stats
        self.t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        if self.stats is not None:
            self.stats[name] = self.stats.get(name, 0.0) + now - self.t
        self.t = now

    def count(self, name: str, n: int) -> None:
        if self.stats is not None:
            self.stats[name] = self.stats.get(name, 0) + n


def _make_one(cfg: GenerateConfig, scene_id: int) -> tuple[int, str, float, str | None]:
    """Skip, write or repair scene ``scene_id``, holding its lock throughout (so a second
    generator of the same id waits, then skips it). Returns ``(id, status, seconds, reason)``."""
    from graspkit.data.scene_lock import scene_lock

    root = Path(cfg.output_dir)
    with scene_lock(root, scene_dirname(scene_id)):
        path = scene_path(root, scene_id)
        reason = check_scene(path, verify=cfg.verify)
        if reason is None:
            return scene_id, "skipped", 0.0, None
        t0 = time.perf_counter()
        scene = generate_scene(cfg, scene_id)
        damaged = path.exists()
        write_scene(root, scene_id, scene, replace=damaged)
        after = check_scene(path, verify=True)
        if after is not None:  # pragma: no cover - the writer validates everything; a disk fault
            raise RuntimeError(f"{path}: just written, yet {after}")
        return scene_id, "repaired" if damaged else "written", time.perf_counter() - t0, reason if damaged else None


def generate_dataset(cfg: GenerateConfig) -> dict[str, Any]:
    """Generate this shard's scenes into ``cfg.output_dir``, resuming.

    Every scene this shard would skip is checked first (:func:`~graspkit.data.format.check_scene`:
    the manifest against its digest, every file's size; every file's sha256 too with
    ``cfg.verify``); a damaged one is generated again and swapped in atomically ("repaired").
    Several generators (shards, or repeated runs) may write into one ``output_dir`` at once: each
    scene is worked on under its lock (:mod:`graspkit.data.scene_lock`), and only temporaries of
    dead writers are removed. ``workers > 1`` uses a process pool.

    Returns:
        ``{"written": [...ids], "repaired": [...ids], "skipped": [...ids], "seconds": {...id: s},
        "damage": {...id: reason of a repaired scene}}``.
    """
    from tqdm import tqdm

    from graspkit.core.errors import InputTypeError
    from graspkit.io import check_writable_dir

    if not isinstance(cfg, GenerateConfig):
        raise InputTypeError(f"cfg: expected a GenerateConfig, got {type(cfg).__name__}")

    root = check_writable_dir(cfg.output_dir, "output_dir")
    clean_stale_temporaries(root)  # only dead writers' temporaries: live ones hold their scene's lock
    ids = cfg.scene_ids()
    out: dict[str, Any] = {"written": [], "repaired": [], "skipped": [], "seconds": {}, "damage": {}}
    bar = tqdm(total=len(ids), desc=f"scenes (shard {cfg.shard_index}/{cfg.num_shards})", disable=not cfg.progress)
    if cfg.workers == 1:
        for sid in ids:
            _record(out, *_make_one(cfg, sid))
            bar.update()
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # each worker renders on one thread; mitsuba's scalar variant is single-threaded anyway
        with ProcessPoolExecutor(max_workers=cfg.workers, initializer=_worker_init) as pool:
            futures = [pool.submit(_make_one, cfg, i) for i in ids]
            for fut in as_completed(futures):
                _record(out, *fut.result())
                bar.update()
    bar.close()
    for key in ("written", "repaired", "skipped"):
        out[key].sort()
    return out


def _record(out: dict[str, Any], sid: int, status: str, sec: float, reason: str | None) -> None:
    out[status].append(sid)
    out["seconds"][sid] = sec
    if reason is not None:
        out["damage"][sid] = reason


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def validate_generate_config(data: dict[str, Any]) -> GenerateConfig:
    try:
        return GenerateConfig.model_validate(data)
    except Exception as exc:  # pragma: no cover - reformatted by graspkit.config.validate_config
        raise ConfigError(str(exc)) from exc

"""Scene set-up and rendering shared by both protocols: the per-cell random generators
(:func:`cell_rng`), the generator's pieces (:class:`SceneSetup`), one rendered view
(:func:`observe`, :class:`Observation`) and the method's inputs (:func:`observation_batch`).
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import ConfigError
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.generate import CameraConfig, ConvexConfig, RenderConfig
from graspkit.eval.protocols.config import AnalyticConfig, EvaluateConfig
from graspkit.sim.grasp_trial import TrialConfig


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

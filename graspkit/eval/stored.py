"""Analytic evaluation on stored scenes (generated or imported): ``graspkit evaluate-scenes``.

Real captures cannot be re-simulated, but their meshes and poses are known, so each method's
grasps are scored the way GraspNet-1Billion scores them: for every view of every scene under
``data`` the method predicts from the stored view (only the inputs it consumes, as in
:func:`graspkit.eval.protocols.observation_batch`), and :func:`graspkit.eval.quality.quality_score`
checks each grasp against the scene's meshes and its table (collision, both jaws on one object,
force closure over the ``mu`` sweep). Per view the method's best-first list gives
:func:`~graspkit.eval.quality.precision_table` (precision@k for ``k = 1..top_k`` and each ``mu``;
missing grasps count as failures); the result averages it over views and reports AP (its mean).
A learned method returns every grasp here unless ``method.options.max_grasps`` is given
(:func:`rank_every_grasp`).

The table is the box the scene was labelled with: ``manifest.render["table"]`` (imported scenes)
or the generator's table (:func:`graspkit.data.generate.scene_table` of its config).

Frames: grasps in the base frame (= the scene's world frame), metres.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveInt

from graspkit.config.schema import ComponentConfig
from graspkit.core.errors import ConfigError
from graspkit.eval.protocols import AnalyticConfig

__all__ = [
    "EvaluateScenesConfig",
    "evaluate_scenes_task",
    "evaluate_stored_scenes",
    "rank_every_grasp",
    "scene_table_mesh",
]


class EvaluateScenesConfig(BaseModel):
    """``graspkit evaluate-scenes data=<root> method=<name>`` (``conf/evaluate_scenes.yaml``)."""

    model_config = ConfigDict(extra="forbid")
    method: ComponentConfig
    models: dict[str, str | None] = Field(default_factory=dict)
    data: str
    top_k: PositiveInt = 50
    max_views: PositiveInt | None = None
    analytic: AnalyticConfig = Field(default_factory=AnalyticConfig)
    threads: PositiveInt | None = None
    output_dir: str | None = None
    progress: bool = True

    def model_post_init(self, _: Any) -> None:
        self.method.check("method")


def scene_table_mesh(scene: Any) -> Any:
    """The table box (trimesh, top ``z = 0``, base frame) a stored scene was labelled against."""
    from graspkit.bop.importer import table_box
    from graspkit.data.generate import GenerateConfig, scene_table
    from graspkit.render import TableGeometry

    m = scene.manifest
    if "table" in m.render:
        t = TableGeometry.model_validate(m.render["table"])
    else:
        raw = m.generator.config.get("config", m.generator.config)  # generate stores {graspkit_version, config}
        gen = {k: v for k, v in raw.items() if k in GenerateConfig.model_fields}
        t = scene_table(GenerateConfig.model_validate(gen))
    return table_box(t.size_xy, t.center_xy, t.thickness)


def _batch(view: Any, scene: Any, consumes: tuple[str, ...], table: Any) -> dict[str, Any]:
    from graspkit.pipeline.inputs import InferenceInput, make_batch

    maps: dict[str, np.ndarray] = {}
    if "sensor_depth" in consumes:
        maps["sensor_depth"] = view.sensor_depth
    if "gt_depth" in consumes:
        maps["depth"] = view.depth
    if "gt_normals" in consumes:
        maps["normals"] = view.normals
        maps["normal_valid"] = view.normal_valid
    name = f"{scene.path.name} view {view.index}"
    inp = InferenceInput(rgb=view.rgb, intrinsics=view.intrinsics, T_base_from_cam=view.T_base_from_cam,
                         platform_normal=view.platform_normal, maps=maps, name=name)  # fmt: skip
    batch = make_batch([inp], {k: "method" for k in maps})
    if "rgb" not in consumes:
        del batch["image"]
    if "gt_objects" in consumes:
        batch["objects"] = [list(scene.objects)]
        batch["obstacles"] = [[(table, np.eye(4))]]
    return batch


def rank_every_grasp(method: Any, options: Mapping[str, Any]) -> Any:
    """``method`` with every grasp returned, unless ``options`` set ``max_grasps``: precision@k is a
    ranked-list metric over ``top_k`` grasps (missing ones count as failures), so a learned
    method's default cap (:data:`graspkit.eval.methods.DEFAULT_MAX_GRASPS`, the five grasps the
    execution protocols choose among) would count grasps it never lost as failures. A
    ``max_grasps`` given in ``options`` is kept (that is then the measurement asked for); a method
    without a pipeline is returned as it is."""
    pipe = getattr(method, "pipeline", None)
    if options.get("max_grasps") is None and getattr(pipe, "max_grasps", 0):
        pipe.max_grasps = 0
        if isinstance(getattr(method, "info", None), dict):
            method.info["max_grasps"] = 0
    return method


def evaluate_stored_scenes(conf: EvaluateScenesConfig, method: Any) -> dict[str, Any]:
    """Score ``method`` on every view under ``conf.data`` (module docstring).

    Returns:
        ``{"method", "data", "n_views", "mus", "top_k", "precision" (top_k x M mean table), "ap",
        "precision_at": {k: {mu: p}} for k in 1, 10, top_k, "per_view": [...]}`` (JSON-able).

    Raises:
        SceneFormatError: a scene that does not load. EmptyDatasetError-like ConfigError: no scene.
    """
    from tqdm import tqdm

    from graspkit.data.format import list_scenes, load_scene
    from graspkit.eval.quality import precision_table, quality_score

    a = conf.analytic
    mus = tuple(float(m) for m in a.mus)
    paths = list_scenes(conf.data)
    if not paths:
        raise ConfigError(f"data: no scene folders under {conf.data}")
    items = [(p, v) for p in paths for v in range(load_scene(p, verify=False).num_views)]
    if conf.max_views is not None:
        items = items[: conf.max_views]
    tables, per_view = [], []
    scene, table = None, None
    for path, v in tqdm(items, desc="evaluate-scenes", disable=not conf.progress):
        if scene is None or scene.path != path:
            scene = load_scene(path)
            table = scene_table_mesh(scene)
        view = scene.view(v)
        grasps = method.predict_grasps(_batch(view, scene, tuple(method.consumes), table))[0]
        if len(grasps):
            objects = [(o.mesh, o.T_world_from_obj) for o in scene.objects]
            q = quality_score(grasps.numpy(), objects, scene.manifest.gripper,
                              obstacles=[(table, np.eye(4))], mus=mus, opening_margin=a.opening_margin,
                              pad_rays=a.pad_rays, contact_tol=a.contact_tol)  # fmt: skip
            mu_min, n_coll = q.mu_min, int(q.collision.sum())
        else:
            mu_min, n_coll = np.zeros(0), 0
        P = precision_table(mu_min, conf.top_k, mus)
        tables.append(P)
        per_view.append({"scene": path.name, "view": v, "n_grasps": len(grasps), "n_collision": n_coll,
                         "n_force_closure": int(np.isfinite(mu_min).sum()), "ap": float(P.mean())})  # fmt: skip
    P = np.mean(tables, axis=0)
    ks = sorted({1, min(10, conf.top_k), conf.top_k})
    return {
        "method": method.describe() if hasattr(method, "describe") else {"name": conf.method.name},
        "data": str(conf.data),
        "n_views": len(items),
        "mus": list(mus),
        "top_k": conf.top_k,
        "precision": P.tolist(),
        "ap": float(P.mean()),
        "precision_at": {str(k): {str(m): float(P[k - 1, j]) for j, m in enumerate(mus)} for k in ks},
        "per_view": per_view,
    }


def format_scene_results(results: dict[str, Any]) -> str:
    """Markdown table: precision@k per friction threshold, AP."""
    mus = results["mus"]
    lines = [f"Analytic evaluation of {results['method'].get('name', '?')} on {results['n_views']} view(s) "
             f"of {results['data']}", "", "| k | " + " | ".join(f"P@k mu={m:g}" for m in mus) + " |",
             "|---|" + "---|" * len(mus)]  # fmt: skip
    for k, row in results["precision_at"].items():
        lines.append(f"| {k} | " + " | ".join(f"{row[str(m)]:.3f}" for m in mus) + " |")
    lines.append(f"\nAP (mean over k = 1..{results['top_k']} and mu): {results['ap']:.3f}")
    return "\n".join(lines)


def evaluate_scenes_task(cfg: Any) -> float:
    """The ``graspkit evaluate-scenes`` Hydra task: validate, build the method, score, write
    ``scene_results.json`` to ``output_dir`` (default the Hydra job directory), print the table.

    Returns:
        AP (for sweepers).
    """
    from graspkit.config import validate_config
    from graspkit.config.hydra import hydra_output_dir
    from graspkit.eval.methods import build_method
    from graspkit.io import atomic_write_json

    conf = validate_config(EvaluateScenesConfig, cfg)
    out = Path(conf.output_dir) if conf.output_dir else hydra_output_dir()
    if conf.threads is not None:
        import torch

        torch.set_num_threads(conf.threads)
    method = rank_every_grasp(build_method(conf.method.name, conf.method.options, conf.models), conf.method.options)
    results = evaluate_stored_scenes(conf, method)
    print(format_scene_results(results))
    if out is not None:
        atomic_write_json(Path(out) / "scene_results.json", results)
        print(f"\nwrote {Path(out) / 'scene_results.json'}")
    ap = results["ap"]
    return ap if math.isfinite(ap) else 0.0

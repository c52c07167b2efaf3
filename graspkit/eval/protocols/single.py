"""The single-object protocol (:func:`run_single_protocol`): success rate over ``positions`` x
``grasps_per_position`` trials per object, paired seen / unseen styles.
"""

from __future__ import annotations

import time
from typing import Any

from graspkit.eval.protocols.config import EvaluateConfig
from graspkit.eval.protocols.scenes import SceneSetup, _camera, _seed_int, cell_rng, observation_batch, observe
from graspkit.eval.protocols.trials import execute_grasps, grasp_order
from graspkit.progress import progress as progress_bar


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

"""The clutter-removal protocol (:func:`run_clutter_protocol`, one round: :func:`run_clutter_round`):
completion rate = removed / initial objects, VGN/GIGA round rules.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from graspkit.eval.protocols.config import ClutterConfig, EvaluateConfig
from graspkit.eval.protocols.scenes import SceneSetup, _camera, _seed_int, cell_rng, observation_batch, observe
from graspkit.eval.protocols.trials import _fell_off, _resettle, avoid_failed_order, execute_grasps, grasp_order
from graspkit.progress import progress as progress_bar


def run_clutter_round(
    conf: EvaluateConfig,
    method: Any,
    objects: Sequence[Any],
    T_base_from_cam: np.ndarray,
    style: str,
    seed: int,
    setup: SceneSetup | None = None,
    every_grasp: bool = False,
) -> dict[str, Any]:
    """One clutter-removal round on settled ``objects`` (PlacedObjects); see the module docstring.

    ``every_grasp`` (rank data, :mod:`graspkit.pipeline.ranking`): each attempt also executes every
    grasp the method returned, each from the attempt's scene, with trial seeds drawn from a stream
    of its own (``seed`` and the attempt's index), and records their successes in the method's order
    as ``"every_grasp"``; the round itself goes on exactly as without (the same selected grasp, seeds
    and scene).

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
    failed_centres: list[np.ndarray] = []  # centres (base frame, m) of the grasps failed since the last removal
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
        every: list[bool] | None = None
        if every_grasp:  # rank data: the outcome of each returned grasp from this scene, its own seeds
            every_rng = np.random.default_rng([int(seed), len(attempts), 1])
            records, _ = execute_grasps(setup, remaining, grasps, len(grasps),
                                        seeds=[_seed_int(every_rng) for _ in range(len(grasps))])  # fmt: skip
            every = [bool(r["success"]) for r in records]
        order = grasp_order(grasps, cc.select, T_base_from_cam, setup.gripper)
        centres = np.asarray(grasps.centers(setup.gripper), dtype=np.float64).reshape(-1, 3)
        avoided = 0
        if cc.avoid_failed > 0 and failed_centres:
            order, avoided = avoid_failed_order(order, centres, np.stack(failed_centres), cc.avoid_failed)
        [trial], batch = execute_grasps(setup, remaining, grasps, 1, order=order, seeds=[_seed_int(rng)])
        result = batch.results[0]
        poses = np.asarray(result.object_poses)
        keep = list(range(len(remaining)))
        if trial["success"]:
            removed += 1
            failures = 0
            failed_centres = []
            keep.remove(result.target)
        else:
            failures += 1
            failed_centres.append(centres[int(order[0])])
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
        if cc.avoid_failed > 0:
            attempts[-1]["avoided"] = avoided
        if every is not None:
            attempts[-1]["every_grasp"] = every
        if failures >= cc.max_consecutive_failures:
            end = f"{failures} consecutive failures"
            break
    n0 = len(objects)
    n_attempts = sum(a["trial"] is not None for a in attempts)
    return {"initial": n0, "removed": removed, "completion": removed / n0, "end": end, "attempts": attempts,
            "fell_off": fell, "successes": removed, "n_attempts": n_attempts}  # fmt: skip


def place_graspable(
    setup: SceneSetup,
    gen: Any,
    models: Sequence[Any],
    rng: np.random.Generator,
    cc: ClutterConfig,
    check_rng: np.random.Generator,
) -> tuple[list[Any], list[list[str]]]:
    """Settle ``models`` (drawing from ``rng``) until every object has a reachable antipodal grasp
    (``cc.require_graspable``, at most ``cc.max_placements`` settlings; :class:`ClutterConfig`).

    Returns:
        ``(placed, rejected)``: the kept placement and, per rejected settling, the names of its
        objects without a reachable grasp -- the last entry also describes the kept placement when
        all ``max_placements`` failed (then ``len(rejected) == max_placements``).
    """
    from graspkit.data.generate import settle_scene_objects
    from graspkit.eval.methods import OracleMethod

    placed = settle_scene_objects(gen, models, rng)
    if not cc.require_graspable:
        return placed, []
    oracle = OracleMethod()
    table = [(setup.table_mesh, np.eye(4))]
    rejected: list[list[str]] = []
    while True:
        _, index = oracle.reachable_grasps(placed, table, _seed_int(check_rng), [setup.parts(p) for p in placed])
        missing = [o.name for i, o in enumerate(placed) if not np.any(index == i)]
        if not missing:
            return placed, rejected
        rejected.append(missing)
        if len(rejected) >= cc.max_placements:
            return placed, rejected
        placed = settle_scene_objects(gen, models, rng)


def run_clutter_protocol(
    conf: EvaluateConfig, method: Any, setup: SceneSetup | None = None, progress: bool = False
) -> list[dict[str, Any]]:
    """Run ``trials`` clutter rounds on each of ``scenes_per_size`` scenes per size; one record per
    round with the scene's exact config."""
    from graspkit.data.generate import choose_objects
    from graspkit.render import style_names

    setup = setup or SceneSetup.from_config(conf)
    cc = conf.clutter
    cells = [(n, s, t) for n in cc.sizes for s in range(cc.scenes_per_size) for t in range(cc.trials)]
    records = []
    for n, s, t in progress_bar(cells, enabled=progress, desc=f"clutter ({method.name})"):
        gen = conf.generate_config(cc.placement, clutter_size=n, min_challenging=cc.min_challenging)
        models = choose_objects(gen, cell_rng(conf.seed, "clutter", n, s, "objects"), "clutter")
        rng = cell_rng(conf.seed, "clutter", n, s, t)
        check_rng = cell_rng(conf.seed, "clutter", n, s, t, "check")
        placed, rejected = place_graspable(setup, gen, models, rng, cc, check_rng)
        cam = _camera(setup, placed, rng)
        style = str(rng.choice(style_names(cc.style_split)))
        round_seed = _seed_int(rng)
        out = run_clutter_round(conf, method, placed, cam, style, round_seed, setup, every_grasp=conf.rank_data)
        out.update({
            "size": n, "scene": s, "round": t,
            "objects": [{"name": o.name, "family": o.model.family, "material": o.material} for o in placed],
            "placements": min(len(rejected) + 1, cc.max_placements) if cc.require_graspable else 1,
            "ungraspable_placements": rejected,
            "cell": {"style": style, "style_split": cc.style_split, "object_split": cc.object_split,
                     "placement": cc.placement, "select": cc.select, "round_seed": round_seed,
                     "T_base_from_cam": cam.tolist(),
                     "T_world_from_obj": [o.T_world_from_obj.tolist() for o in placed]},
        })  # fmt: skip
        records.append(out)
    return records

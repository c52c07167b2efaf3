"""Speed of the evaluation protocols (:mod:`graspkit.eval.protocols`): the analytic check and the
physics trial per grasp, and the time of the full default protocol, measured on a sample and
extrapolated.

    python benchmarks/protocol_speed.py                     # oracle + depth_sensor, 4 families
    python benchmarks/protocol_speed.py --methods oracle depth_sensor monograsp_untrained
    python benchmarks/protocol_speed.py --families mug can --width 160 --height 120

What is timed (single process, ``torch`` on one thread: ``graspkit evaluate -m`` runs one job per
method, joblib one per core):

1. **analytic check**: :func:`graspkit.eval.quality.quality_score` (python-fcl collision, ray-cast
   finger contacts, force closure over 6 mu) on the oracle's grasps of settled single-object scenes
   and of a 4-object clutter scene -> checks/s;
2. **physics trial**: :meth:`graspkit.sim.GraspTrialSim.run_batch` on the same grasps -> trials/s;
3. **protocol cells**, end to end through :func:`run_single_protocol` / :func:`run_clutter_protocol`
   at the default camera (320 x 240) and ``spp`` (16): seconds per single-object position (settle,
   render, predict, 5 trials with their analytic checks) for each sampled family and both style
   splits, and per clutter round (4 objects, one scene, one round);
4. the **default protocol** extrapolated: (13 families x 1 object x 2 style splits x 3 positions =
   78 positions) x mean seconds per position + (2 sizes x 3 scenes x 2 rounds = 12 rounds) x
   seconds per round; and the 4-method sweep on 2 cores (2 jobs at a time).

The extrapolation is honest only as far as the sample is: positions cost about the same for every
family (one render, one prediction, 5 trials), but a clutter round's length depends on how many
grasps the method gets right (each attempt renders and predicts again), so the clutter figure is
the sampled round's time per attempt times the attempts a round can take (4-5 objects, at most
``2 n + 1`` attempts under the 2-consecutive-failures rule) — given as a range.
``monograsp_untrained`` is the default (``preset=quick``) MonoGraspNet architecture with random
weights: its inference time equals a trained one's (up to the number of detections, 50 at most).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def _register_methods() -> None:
    import graspkit.builtin.methods as builtin_methods
    from graspkit.registry import get_registry

    reg = get_registry()
    if "oracle" not in reg.names("method"):
        reg.register_plugin(builtin_methods, "graspkit.builtin.methods")


def _untrained_monograsp(crop_size: int = 48):
    import torch

    from graspkit.eval.methods import PipelineMethod
    from graspkit.pipeline.pipeline import GraspPipeline, PipelineConfig

    cfg = PipelineConfig(representation={"name": "monograsp"}, detector={"name": "heatmap"},
                         normal_source={"name": "learned"}, head={"name": "dwa"}, backbone={"name": "resnet18"},
                         crop={"radius": 24, "size": crop_size})  # fmt: skip
    torch.manual_seed(0)
    return PipelineMethod(GraspPipeline.from_config(cfg).eval(), name="monograsp_untrained")


def _method(name: str):
    from graspkit.eval.methods import build_method

    return _untrained_monograsp() if name == "monograsp_untrained" else build_method(name)


def grasp_rates(conf, setup, families: list[str]) -> None:
    """Analytic checks/s and physics trials/s on the oracle's grasps."""
    from graspkit.data.generate import choose_objects, settle_scene_objects
    from graspkit.data.objects import object_library
    from graspkit.eval.methods import OracleMethod, OracleSettings
    from graspkit.eval.quality import quality_score
    from graspkit.sim import GraspTrialSim, SceneObject

    oracle = OracleMethod(OracleSettings(max_grasps=60))
    lib = {o.family: o for o in object_library("all", seed=0)}
    scenes = []
    for fam in families:
        placed = settle_scene_objects(conf.generate_config("upright"), [lib[fam]], np.random.default_rng(0))
        scenes.append((fam, placed))
    gen = conf.generate_config("drop", clutter_size=4, min_challenging=1)
    models = choose_objects(gen, np.random.default_rng(1), "clutter")
    scenes.append(("clutter x4", settle_scene_objects(gen, models, np.random.default_rng(1))))
    print("\n## per grasp (oracle grasps, one process)\n")
    print("| scene | grasps | analytic checks/s | physics trials/s | physics success | analytic force closure |")
    print("|---|---|---|---|---|---|")
    for name, placed in scenes:
        parts = [setup.parts(o) for o in placed]
        g = oracle.grasps_for_scene(placed, [(setup.table_mesh, np.eye(4))], np.array([0.0, 0.0, 1.0]), 0, parts)
        if len(g) == 0:
            print(f"| {name} | 0 | - | - | - | - |")
            continue
        t0 = time.perf_counter()
        q = quality_score(g, [(o.mesh, o.T_world_from_obj) for o in placed], setup.gripper,
                          obstacles=[(setup.table_mesh, np.eye(4))])  # fmt: skip
        t_analytic = time.perf_counter() - t0
        sim = GraspTrialSim([SceneObject(o.mesh, o.T_world_from_obj, parts=p) for o, p in zip(placed, parts)],
                            config=conf.trial, table_size=setup.table.size_xy)  # fmt: skip
        batch = sim.run_batch(g.poses, g.widths, seeds=0)
        print(f"| {name} | {len(g)} | {len(g) / t_analytic:.0f} | {len(g) / batch.wall_time:.0f} | "
              f"{batch.success_rate:.2f} | {np.isfinite(q.mu_min).mean():.2f} |")  # fmt: skip


def protocol_cells(conf, methods: list[str], families: list[str]) -> dict[str, dict[str, float]]:
    from graspkit.eval.protocols import SceneSetup, run_clutter_protocol, run_single_protocol

    setup = SceneSetup.from_config(conf)
    single_conf = conf.model_copy(update={"single": conf.single.model_copy(update={"families": families,
                                                                                    "positions": 1})})  # fmt: skip
    clutter_conf = conf.model_copy(update={"clutter": conf.clutter.model_copy(update={"sizes": [4],
                                                                                       "scenes_per_size": 1,
                                                                                       "trials": 1})})  # fmt: skip
    out = {}
    print("\n## protocol cells, end to end (one process)\n")
    print("| method | s per position (mean, min-max) | s predicting per position | single success | "
          "s per clutter round | attempts | s per attempt |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name in methods:
        method = _method(name)
        per = []
        t_all = time.perf_counter()
        recs = []
        for fam in families:
            c = single_conf.model_copy(update={"single": single_conf.single.model_copy(update={"families": [fam]})})
            t0 = time.perf_counter()
            r = run_single_protocol(c, method, setup)
            per += [(time.perf_counter() - t0) / len(r)] * len(r)
            recs += r
        t_single = time.perf_counter() - t_all
        succ = sum(x["successes"] for x in recs) / sum(len(x["trials"]) for x in recs)
        t0 = time.perf_counter()
        [rnd] = run_clutter_protocol(clutter_conf, method, setup)
        t_round = time.perf_counter() - t0
        n_att = max(1, len(rnd["attempts"]))
        pred = statistics.mean(x["predict_seconds"] for x in recs)
        print(f"| {name} | {t_single / len(recs):.2f} ({min(per):.2f}-{max(per):.2f}) | {pred:.2f} | {succ:.2f} | "
              f"{t_round:.1f} | {len(rnd['attempts'])} ({rnd['end']}) | {t_round / n_att:.2f} |")  # fmt: skip
        out[name] = {"position": t_single / len(recs), "attempt": t_round / n_att}
    return out


def extrapolate(conf, cells: dict[str, dict[str, float]]) -> None:
    from graspkit.data.objects import families_in_split

    n_fam = sum(len(families_in_split(s)) for s in conf.single.object_splits)
    positions = n_fam * conf.single.objects_per_family * len(conf.single.style_splits) * conf.single.positions
    rounds = len(conf.clutter.sizes) * conf.clutter.scenes_per_size * conf.clutter.trials
    lo_att = sum(conf.clutter.scenes_per_size * conf.clutter.trials * 1 for n in conf.clutter.sizes)
    hi_att = sum(conf.clutter.scenes_per_size * conf.clutter.trials * (2 * n + 1) for n in conf.clutter.sizes)
    print(f"\n## default protocol, extrapolated: {positions} positions x {conf.single.grasps_per_position} grasps; "
          f"{rounds} clutter rounds ({lo_att}-{hi_att} attempts)\n")  # fmt: skip
    print("| method | single protocol (min) | clutter protocol (min) | total on 1 core (min) |")
    print("|---|---|---|---|")
    totals = []
    for name, c in cells.items():
        single = positions * c["position"] / 60
        clo, chi = lo_att * c["attempt"] / 60, hi_att * c["attempt"] / 60
        totals.append((single + clo, single + chi))
        print(f"| {name} | {single:.1f} | {clo:.1f}-{chi:.1f} | {single + clo:.1f}-{single + chi:.1f} |")
    if totals:
        lo, hi = statistics.mean(t[0] for t in totals), statistics.mean(t[1] for t in totals)
        print(
            f"\n4-method sweep on 2 cores (2 jobs at a time, mean job {lo:.0f}-{hi:.0f} min): about "
            f"{2 * lo:.0f}-{2 * hi:.0f} min wall, if the two jobs do not slow each other down."
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["oracle", "depth_sensor"],
                    help="registered methods, or monograsp_untrained")  # fmt: skip
    ap.add_argument("--families", nargs="+", default=["mug", "can", "wine_glass", "jar"])
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--spp", type=int, default=16)
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    _register_methods()
    from graspkit.eval.protocols import EvaluateConfig, SceneSetup

    conf = EvaluateConfig.model_validate({"method": {"name": "oracle"}, "progress": False,
                                          "camera": {"width": args.width, "height": args.height},
                                          "render": {"spp": args.spp}})  # fmt: skip
    print(f"# graspkit evaluate speed: camera {args.width}x{args.height}, spp {args.spp}, torch threads 1")
    t0 = time.perf_counter()
    grasp_rates(conf, SceneSetup.from_config(conf), args.families)
    cells = protocol_cells(conf, args.methods, args.families)
    extrapolate(conf, cells)
    print(f"\n(benchmark wall time {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()

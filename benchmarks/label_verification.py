"""Physics-verified labels: label yield and verification throughput on this machine.

    python benchmarks/label_verification.py --scenes 6 --verify 40

For ``--scenes`` generator scenes (:func:`graspkit.data.generate.choose_objects` of the familiar and
the unfamiliar split, alternately single and 4-object clutter, ``drop``-settled as ``graspkit generate``
does), labels each scene three times with the generator's labeller (:func:`graspkit.data.generate.scene_grasps`,
300 samples, 8 rotations): sampling approaches all round the contact axis (``max_approach_up_deg =
None``, format version 1's labeller), without approaches that point upwards (``max_approach_up_deg =
0``, ``table_clearance = None``: the labeller of 2026-12-21), and, the default, only where the open hand
clears the table top by 3 mm (``table_clearance = 0.003``), and prints, per setting, the candidates, how many survive
the scene collision check (the *yield*), and -- executing up to ``--verify`` collision-free grasps per
scene, spread over the set, on their object alone (:func:`graspkit.data.generate.verify_scene_grasps`'s
trial: approach, close, lift, shake) -- the fraction that held and the verification rate in grasps per
CPU-second of the one thread (the per-core rate, whatever else shares the machine) and per wall second
(model compilation included, as in generation).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.format import TRIAL_OUTCOMES
from graspkit.data.generate import (
    GenerateConfig,
    GraspLabelConfig,
    choose_objects,
    scene_grasps,
    scene_parts,
    scene_table,
    settle_scene_objects,
    table_mesh,
    verify_scene_grasps,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=6)
    ap.add_argument("--verify", type=int, default=40, help="collision-free grasps executed per scene and setting")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    gripper = ParallelJawGripper.panda()
    settings = {
        "all round (v1)": {"max_approach_up_deg": None},
        "not upwards (2026-12-21)": {"max_approach_up_deg": 0.0, "table_clearance": None},
        "clearing the table (default)": {},
    }
    rows: dict[str, Counter] = {k: Counter() for k in settings}
    outcomes: dict[str, Counter] = {k: Counter() for k in rows}
    for s in range(args.scenes):
        split = ("familiar", "unfamiliar")[s % 2]
        layout = ("single", "clutter")[(s // 2) % 2]
        cfg = GenerateConfig(seed=args.seed, object_split=split, clutter_objects=(4, 4), progress=False)
        rng = np.random.default_rng([args.seed, s])
        models = choose_objects(cfg, rng, layout)
        placed = settle_scene_objects(cfg, models, rng)
        geom = scene_table(cfg)
        table = table_mesh(geom.size_xy, geom.thickness)
        parts = scene_parts(cfg, models)
        for name, options in settings.items():
            label_cfg = GraspLabelConfig(**options)
            t0 = time.perf_counter()
            grasps, index, free = scene_grasps(placed, gripper, label_cfg, table, np.random.default_rng([s, 1]))
            t_label = time.perf_counter() - t0
            idx = np.flatnonzero(free)
            pick = np.zeros_like(free)
            pick[idx[np.unique(np.linspace(0, idx.size - 1, min(args.verify, idx.size)).astype(int))]] = idx.size > 0
            t0, c0 = time.perf_counter(), time.process_time()
            codes = verify_scene_grasps(placed, grasps, index, pick, label_cfg, parts, geom.size_xy, seed=s)
            t_verify, c_verify = time.perf_counter() - t0, time.process_time() - c0
            r = rows[name]
            r["candidates"] += len(grasps)
            r["collision_free"] += int(free.sum())
            r["executed"] += int(pick.sum())
            r["held"] += int((codes == 0).sum())
            r["label_s"] += t_label
            r["verify_s"] += t_verify
            r["verify_cpu_s"] += c_verify
            outcomes[name].update(TRIAL_OUTCOMES[c] for c in codes[codes >= 0])
        print(f"scene {s} ({split}, {layout}: {', '.join(m.name for m in models)}) done", flush=True)
    print(f"\n{args.scenes} scenes, up to {args.verify} executed grasps per scene and setting")
    print("| approaches | candidates | collision-free (yield) | executed | held | grasps/s per CPU-second | wall |")
    print("|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        yield_ = r["collision_free"] / max(r["candidates"], 1)
        print(
            f"| {name} | {r['candidates']} | {r['collision_free']} ({yield_:.1%}) "
            f"| {r['executed']} | {r['held']} ({r['held'] / max(r['executed'], 1):.1%}) "
            f"| {r['executed'] / max(r['verify_cpu_s'], 1e-9):.1f} | {r['executed'] / max(r['verify_s'], 1e-9):.1f} |"
        )
    for name, c in outcomes.items():
        print(f"{name}: outcomes {dict(c)}")


if __name__ == "__main__":
    main()

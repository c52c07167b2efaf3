"""Throughput of the analytic grasp-quality check (:func:`graspkit.eval.quality.quality_score`):
gripper collision (python-fcl), finger contacts (trimesh ray casting, ``--pad-rays`` per pad) and
the GraspNet-1Billion force-closure sweep over mu in (1.2, 1.0, 0.8, 0.6, 0.4, 0.2).

    python benchmarks/quality_speed.py                      # 2000 grasps, 3x3 rays per pad
    python benchmarks/quality_speed.py --n 5000 --pad-rays 5 5 --repeat 3

Scene: a table and four objects (box, cylinder, trapezoid prism, hollow cup), the grasps are
antipodal samples on the objects placed in the scene without collision filtering (so all
branches run: collisions, misses, passes). Prints checks/s per stage and for the whole score
(best of ``--repeat`` runs, single process).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import trimesh

from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.labels import place_grasps, sample_antipodal_grasps
from graspkit.eval.quality import GRASPNET_MUS, finger_contacts, force_closure, gripper_collision, quality_score


def translation(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def scene():
    outer = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48)
    inner = trimesh.creation.cylinder(radius=0.035, height=0.10, sections=48)
    inner.apply_translation([0.0, 0.0, 0.005])
    cup = trimesh.boolean.difference([outer, inner], engine="manifold")
    h, b, top = 0.03, 0.03, 0.03 - 0.03 * np.tan(np.deg2rad(15.0))
    prism = trimesh.convex.convex_hull(
        np.array([(sx * w, sy * 0.06, z) for z, w in ((0.0, b), (h, top)) for sx in (-1, 1) for sy in (-1, 1)])
    )
    objects = [
        (trimesh.creation.box(extents=(0.04, 0.07, 0.05)), translation(0.0, 0.0, 0.025)),
        (trimesh.creation.cylinder(radius=0.025, height=0.08, sections=32), translation(-0.15, 0.1, 0.04)),
        (prism, translation(0.15, 0.05, 0.0)),
        (cup, translation(0.0, -0.18, 0.05)),
    ]
    table = (trimesh.creation.box(extents=(1.0, 1.0, 0.1)), translation(0.0, 0.0, -0.05))
    return objects, [table]


def candidates(objects, gripper: ParallelJawGripper, n: int, seed: int) -> GraspSet:
    per = max(1, n // (8 * len(objects)) + 1)
    sets = []
    for k, (mesh, T) in enumerate(objects):
        g = sample_antipodal_grasps(mesh, gripper, n_samples=per, n_rotations=8, rng=seed + k, check_collision=False)
        sets.append(place_grasps(g, T))
    g = GraspSet.concatenate(sets)
    idx = np.random.default_rng(seed).permutation(len(g))[:n]
    return g.subset(np.resize(idx, n))


def best_time(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=2000, help="grasps per run")
    ap.add_argument("--pad-rays", type=int, nargs=2, default=(3, 3), metavar=("NY", "NZ"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    gripper = ParallelJawGripper.panda()
    objects, obstacles = scene()
    grasps = candidates(objects, gripper, args.n, args.seed)
    scene_meshes = objects + obstacles
    pad = tuple(args.pad_rays)
    n = len(grasps)

    contacts = finger_contacts(grasps, scene_meshes, gripper, pad_rays=pad)
    stages = {
        "gripper collision (fcl)": lambda: gripper_collision(grasps, scene_meshes, gripper),
        f"finger contacts ({pad[0]}x{pad[1]} rays/pad)": lambda: finger_contacts(
            grasps, scene_meshes, gripper, pad_rays=pad
        ),
        "force closure, 6 mu": lambda: force_closure(contacts, GRASPNET_MUS),
        "quality_score (all of it)": lambda: quality_score(grasps, objects, gripper, obstacles=obstacles, pad_rays=pad),
    }
    q = quality_score(grasps, objects, gripper, obstacles=obstacles, pad_rays=pad)
    print(f"{n} grasps on {len(objects)} objects + table; best of {args.repeat}, one process")
    print(
        f"collision {q.collision.mean():.1%}, valid contacts {q.contacts.valid.mean():.1%}, "
        f"force closure at 1.2 {q.force_closure[0].mean():.1%}, quality > 0 {(q.quality > 0).mean():.1%}"
    )
    print()
    print("| stage | checks/s |")
    print("|---|---|")
    for name, fn in stages.items():
        print(f"| {name} | {n / best_time(fn, args.repeat):,.0f} |")


if __name__ == "__main__":
    main()

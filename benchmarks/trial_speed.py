"""Physics grasp-trial throughput (:mod:`graspkit.sim.grasp_trial`) on this machine.

    python benchmarks/trial_speed.py --trials 100 --workers 2

Two scenes, each with and without shaking, run with 1 and ``--workers`` threads:

* ``box``: one 5 x 6 x 4 cm box, top-down grasps across either side (+-0.15 rad) with pose noise
  (3 mm, 0.05 rad);
* ``clutter``: a mug, a box, a can and a jar from :mod:`graspkit.data.objects`, placed upright by
  :func:`graspkit.sim.settle.settle_objects`, and grasps from the labeller
  (:func:`graspkit.data.labels.sample_antipodal_grasps`, kept if collision-free at the grasp
  pose) - the trials MonoGraspNet's labels go through.

Then, for the clutter trials that ran to the end, the same open-loop set points are replayed with
``mujoco.rollout`` (C++ threads, no Python between steps; the replay must reproduce the trial's
final state bit for bit), which shows what the Python control loop costs; and MuJoCo's own timers
split one trial's step time into collision, constraint solve and the rest.
Model building and convex decomposition are excluded from the rates (printed separately).
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import numpy as np
import trimesh
from mujoco import rollout

from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.se3 import rotmat_from_axis_angle
from graspkit.data.labels import collision_free_mask, place_grasps, sample_antipodal_grasps
from graspkit.data.objects import make_object
from graspkit.sim import body_poses, convex_parts, settle_objects
from graspkit.sim.grasp_trial import ROLLOUT_CONTROL_SPEC, GraspTrialSim, SceneObject, TrialBatch, TrialOutcome

GRIPPER = ParallelJawGripper.panda()


def box_scene(n: int, rng: np.random.Generator) -> tuple[list[SceneObject], np.ndarray, np.ndarray]:
    box = trimesh.creation.box((0.05, 0.06, 0.04))
    box.apply_translation([0.0, 0.0, 0.02])
    # Closing across the 5 cm or the 6 cm side, +-0.15 rad off square.
    across_y = rng.integers(0, 2, size=n)
    yaw = across_y * (np.pi / 2) + rng.uniform(-0.15, 0.15, size=n)
    R = rotmat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (n, 1)), yaw) @ np.diag([1.0, -1.0, -1.0])
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = np.array([0.0, 0.0, 0.02]) - GRIPPER.contact_depth * R[:, :, 2]
    return [SceneObject(box, np.eye(4), mass=0.3)], T, np.where(across_y == 1, 0.06, 0.05)


def clutter_scene(n: int) -> tuple[list[SceneObject], np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(0)
    objs = [make_object(f, rng, index=i) for i, f in enumerate(["mug", "box", "can", "jar"])]
    meshes = [o.mesh for o in objs]
    t0 = time.perf_counter()
    parts = [convex_parts(m, max_parts=12, resolution=20_000) for m in meshes]
    t_parts = time.perf_counter() - t0
    poses = settle_objects(meshes, 0, mode="upright", parts=parts, masses=[0.3] * len(meshes))
    sets = [
        place_grasps(sample_antipodal_grasps(m, GRIPPER, n_samples=200, rng=i, n_rotations=4), P)
        for i, (m, P) in enumerate(zip(meshes, poses))
    ]
    grasps = GraspSet.concatenate([s for s in sets if len(s)])
    table = trimesh.creation.box((1.0, 1.0, 0.05))
    T_table = np.eye(4)
    T_table[2, 3] = -0.025
    free = collision_free_mask(grasps, [(table, T_table), *zip(meshes, poses)], GRIPPER)
    idx = np.flatnonzero(free)
    idx = np.sort(rng.choice(idx, size=n, replace=len(idx) < n))  # spread over all objects
    scene = [SceneObject(m, P, mass=0.3, parts=p) for m, P, p in zip(meshes, poses, parts)]
    return scene, np.asarray(grasps.poses)[idx], np.asarray(grasps.widths)[idx], t_parts


def outcome_summary(counts: dict[TrialOutcome, int]) -> str:
    short = {
        TrialOutcome.SUCCESS: "ok",
        TrialOutcome.COLLISION_PREGRASP: "pre",
        TrialOutcome.COLLISION_APPROACH: "appr",
        TrialOutcome.NO_CONTACT: "noc",
        TrialOutcome.SLIPPED_LIFT: "slipL",
        TrialOutcome.SLIPPED_SHAKE: "slipS",
        TrialOutcome.UNSTABLE: "unst",
    }
    return " ".join(f"{short[o]} {c}" for o, c in counts.items() if c)


def replay_with_rollout(sim: GraspTrialSim, poses: np.ndarray, widths: np.ndarray, nthread: int, loop: TrialBatch):
    """Replay full-length trials open loop with ``mujoco.rollout``; check the final states against
    the trial loop's ``loop``. Returns (wall seconds, physics steps)."""
    m = sim.model
    x0, ctrl = sim.rollout_inputs(poses, widths, seeds=0)
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    t0 = time.perf_counter()
    states, _ = rollout.rollout(
        m, datas, x0, ctrl, control_spec=ROLLOUT_CONTROL_SPEC, initial_warmstart=np.zeros((len(x0), m.nv))
    )
    wall = time.perf_counter() - t0
    nq = m.nq
    final_loop = np.stack([r.object_poses[:, :3, 3] for r in loop.results])
    d = mujoco.MjData(m)
    for i, st in enumerate(states[:, -1]):
        d.qpos[:] = st[1 : 1 + nq]  # mjSTATE_FULLPHYSICS = (time, qpos, qvel, act, ...)
        mujoco.mj_kinematics(m, d)
        got = body_poses(m, d, sim.object_names)[:, :3, 3]
        if not np.array_equal(got, final_loop[i]):
            raise RuntimeError(f"rollout replay of trial {i} differs from the trial loop")
    return wall, ctrl.shape[0] * ctrl.shape[1]


def step_breakdown(sim: GraspTrialSim, T: np.ndarray, w: float) -> dict[str, float]:
    """Share of MuJoCo's step time per stage over one trial (timers need a time callback)."""
    mujoco.set_mjcb_time(lambda: time.perf_counter() * 1e6)
    try:
        sim.run(T, w)
    finally:
        mujoco.set_mjcb_time(None)
    t = sim.data.timer
    step = t[mujoco.mjtTimer.mjTIMER_STEP].duration
    col = t[mujoco.mjtTimer.mjTIMER_POS_COLLISION].duration
    con = t[mujoco.mjtTimer.mjTIMER_CONSTRAINT].duration
    make = t[mujoco.mjtTimer.mjTIMER_POS_MAKE].duration + t[mujoco.mjtTimer.mjTIMER_POS_PROJECT].duration
    return {
        "collision detection": col / step,
        "constraint solver": con / step,
        "constraint assembly": make / step,
        "rest (kinematics, inertia, integration)": 1.0 - (col + con + make) / step,
    }


def best_of(repeat: int, run) -> tuple[TrialBatch, float]:
    """The fastest of ``repeat`` identical runs (the machine is shared: the minimum is the least
    disturbed), with its process CPU seconds."""
    best, best_cpu = None, 0.0
    for _ in range(repeat):
        c0 = time.process_time()
        batch = run()
        cpu = time.process_time() - c0
        if best is None or batch.wall_time < best.wall_time:
            best, best_cpu = batch, cpu
    return best, best_cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=100, help="trials per scene and setting")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement; the fastest is reported")
    args = ap.parse_args()
    n = args.trials

    t0 = time.perf_counter()
    box_objs, box_T, box_w = box_scene(n, np.random.default_rng(0))
    clutter_objs, clutter_T, clutter_w, t_parts = clutter_scene(n)
    t_setup = time.perf_counter() - t0
    print(f"mujoco {mujoco.__version__}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    print(f"setup: {t_setup:.1f} s (convex decomposition of the clutter objects {t_parts:.1f} s)")
    print()
    cols = ["scene", "shake", "sleep", "threads", "trials", "trials/s", "trials/min", "CPU ms/trial", "sim s/trial"]
    print("| " + " | ".join([*cols, "outcomes"]) + " |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    sims = {}
    builds = []
    noise = {"pose_noise_translation": 0.003, "pose_noise_rotation": 0.05}
    for name, objs, T, w, shake, sleep, extra in [
        ("box", box_objs, box_T, box_w, False, True, noise),
        ("box", box_objs, box_T, box_w, True, True, noise),
        ("clutter", clutter_objs, clutter_T, clutter_w, False, True, {}),
        ("clutter", clutter_objs, clutter_T, clutter_w, True, True, {}),
        ("clutter", clutter_objs, clutter_T, clutter_w, False, False, {}),
    ]:
        tb = time.perf_counter()
        sim = GraspTrialSim(objs, shake=shake, sleep=sleep, **extra)
        builds.append(time.perf_counter() - tb)
        sims[(name, shake, sleep)] = sim
        for k in sorted({1, args.workers}):
            batch, cpu = best_of(args.repeat, lambda s=sim, T=T, w=w, k=k: s.run_batch(T, w, seeds=0, workers=k))
            sim_time = sum(r.sim_time for r in batch.results)
            rate = n / batch.wall_time
            print(
                f"| {name} | {'on' if shake else 'off'} | {'on' if sleep else 'off'} | {k} | {n} | {rate:.1f} | "
                f"{60 * rate:.0f} | {1e3 * cpu / n:.1f} | {sim_time / n:.2f} | {outcome_summary(batch.counts())} |"
            )
    print(f"model build (not in the rates): {1e3 * min(builds):.0f}-{1e3 * max(builds):.0f} ms per scene")

    sim = sims[("clutter", False, True)]
    batch = sim.run_batch(clutter_T, clutter_w, seeds=0)
    full = np.array([r.outcome in (TrialOutcome.SUCCESS, TrialOutcome.SLIPPED_LIFT) for r in batch.results])
    P, W = clutter_T[full], clutter_w[full]
    loop, _ = best_of(args.repeat, lambda: sim.run_batch(P, W, seeds=0))
    loop_steps = sum(r.sim_time for r in loop.results) / sim.model.opt.timestep
    print()
    print(f"open-loop replay of the {len(P)} full-length clutter trials (no shake), same final states:")
    print("| runner | threads | steps/s | trials/s |")
    print("|---|---|---|---|")
    rate = len(P) / loop.wall_time
    print(f"| trial loop (Python set points, checks) | 1 | {loop_steps / loop.wall_time:.0f} | {rate:.1f} |")
    for k in sorted({1, args.workers}):
        wall, steps = min(replay_with_rollout(sim, P, W, k, loop) for _ in range(args.repeat))
        print(f"| mujoco.rollout (C++, no checks) | {k} | {steps / wall:.0f} | {len(P) / wall:.1f} |")

    print()
    print("step time by stage, one clutter trial (MuJoCo timers):")
    print("| stage | share |")
    print("|---|---|")
    for stage, share in step_breakdown(sim, P[0], float(W[0])).items():
        print(f"| {stage} | {share:.0%} |")


if __name__ == "__main__":
    main()

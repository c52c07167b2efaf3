"""Dataset generation speed for the default ``graspkit generate`` config (240x320, 32 spp,
mixed single/clutter scenes, 3 views): render frames/s, labels/s (antipodal sampling +
collision checks), and scenes/hour on this machine with ``--workers`` processes.

    python benchmarks/generate_speed.py --scenes 4 --workers 2

Stage times are measured single-process (one core) on ``--scenes`` scenes; scenes/hour is the
wall-clock throughput of ``generate_dataset`` with ``--workers`` processes on the same scenes.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from graspkit.data.generate import GenerateConfig, generate_dataset, generate_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--spp", type=int, default=32)
    args = ap.parse_args()
    base = {"render": {"spp": args.spp}, "progress": False}
    stats: dict[str, float] = {}
    cfg = GenerateConfig(**base)
    t0 = time.perf_counter()
    for sid in range(args.scenes):
        generate_scene(cfg, sid, stats)
    single = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        generate_dataset(GenerateConfig(output_dir=tmp, n_scenes=args.scenes, workers=args.workers, **base))
        wall = time.perf_counter() - t0
    frames, grasps = stats["n_frames"], stats["n_grasps"]
    cam = cfg.camera
    print(f"default config: {cam.width}x{cam.height}, {args.spp} spp, {cfg.views} views, {cfg.layout} layout")
    print()
    print("| figure | value |")
    print("|---|---|")
    print(f"| render (path-traced RGB + GT geometry), 1 process | {frames / stats['render']:.2f} frames/s |")
    print(f"| sensor depth simulation | {frames / stats['sensor']:.1f} frames/s |")
    print(f"| labels (antipodal sampling + scene collision check) | {grasps / stats['labels']:.0f} labels/s |")
    kps = stats["n_keypoints"] / frames
    print(f"| visible-keypoint labelling | {frames / stats['keypoints']:.1f} views/s, {kps:.0f} keypoints/view |")
    print(f"| physics settling | {stats['settle'] / args.scenes:.2f} s/scene |")
    print(f"| one scene in memory, 1 process (writing excluded) | {single / args.scenes:.1f} s |")
    print(f"| scenes/hour, {args.workers} worker processes | {3600 * args.scenes / wall:.0f} |")
    print(f"| collision-free share of candidate grasps | {stats['n_collision_free'] / grasps:.1%} |")


if __name__ == "__main__":
    main()

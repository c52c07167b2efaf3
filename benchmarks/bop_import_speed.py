"""Images per second through ``graspkit import-bop``, with the time of each stage.

    python benchmarks/bop_import_speed.py                              # synthetic BOP set (see below)
    python benchmarks/bop_import_speed.py --root /data/bop/ycbv --split test --limit 20
    python benchmarks/bop_import_speed.py --n-samples 300 --variant llvm_ad_rgb --workers 2

Without ``--root`` a BOP dataset is made first (not timed): ``--scenes`` generated clutter scenes of
4 objects with ``--views`` views at ``--width`` x ``--height`` (``graspkit generate``), written by
``export-bop``. Then every image is imported once per stage-timed pass (one process,
:func:`graspkit.bop.importer.import_image` with its per-stage clock, writing included), and the whole
split once more through :func:`graspkit.bop.import_bop` with ``--workers`` processes. The first
image of the single-process pass also pays Mitsuba's start-up; it is reported separately. Wall seconds
depend on what else runs; the CPU seconds per image are printed too.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def make_dataset(base: Path, args: argparse.Namespace) -> tuple[Path, str]:
    from graspkit.bop import ExportBopConfig, export_bop
    from graspkit.data.generate import GenerateConfig, generate_dataset

    scenes = base / "generated"
    generate_dataset(
        GenerateConfig(output_dir=str(scenes), n_scenes=args.scenes, views=args.views, layout="clutter",
                       clutter_objects=(4, 4), camera={"width": args.width, "height": args.height},
                       render={"spp": 4, "variant": args.variant}, grasps={"n_samples": 40}, progress=False)
    )  # fmt: skip
    export_bop(ExportBopConfig(scenes_root=str(scenes), output_dir=str(base / "bop"), progress=False))
    return base / "bop", "test"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=None, help="a BOP dataset (default: make a synthetic one)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--limit", type=int, default=None, help="import at most this many images")
    ap.add_argument("--scenes", type=int, default=2)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--n-samples", type=int, default=300, help="antipodal samples per object (the default config's)")
    ap.add_argument("--plane", default="auto", choices=["auto", "ransac", "objects", "dataset_world"])
    ap.add_argument("--variant", default="scalar_rgb")
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()

    from graspkit.bop import ImportBopConfig, import_bop, read_bop_split
    from graspkit.bop.importer import graspkit_scene_id, import_image
    from graspkit.data.format import write_scene

    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        root, split = (Path(args.root), args.split) if args.root else make_dataset(base, args)
        images, _ = read_bop_split(root, split)
        images = images[: args.limit]
        scenes = sorted({im.scene_id for im in images})

        def cfg(out: str, workers: int = 1) -> ImportBopConfig:
            return ImportBopConfig(root=str(root), split=split, output_dir=out, scenes=scenes, workers=workers,
                                   grasps={"n_samples": args.n_samples}, plane={"method": args.plane},
                                   variant=args.variant, progress=False, on_missing_model="skip")  # fmt: skip

        c = cfg(str(base / "single"))
        stats: dict[str, float] = {}
        seconds, cpu = [], []
        for im in images:
            t0, c0 = time.perf_counter(), time.process_time()
            scene = import_image(c, im, stats)
            t1 = time.perf_counter()
            write_scene(c.output_dir, graspkit_scene_id(im.scene_id, im.im_id), scene)
            stats["write"] = stats.get("write", 0.0) + time.perf_counter() - t1
            seconds.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        n = len(images)
        W, H = images[0].width, images[0].height
        print(f"{n} BOP images of {W}x{H} px, {sum(len(im.gt) for im in images) / n:.1f} objects each, "
              f"n_samples={args.n_samples}, plane={args.plane}, variant={args.variant}")  # fmt: skip
        print(f"single process: {n / sum(seconds):.2f} images/s ({sum(seconds) / n:.2f} s/image; first image "
              f"{seconds[0]:.2f} s, the rest {sum(seconds[1:]) / max(n - 1, 1):.2f} s/image)")  # fmt: skip
        print(f"  CPU seconds per image (all threads of the process; what a quiet core needs): "
              f"{sum(cpu[1:]) / max(n - 1, 1):.2f} after the first ({cpu[0]:.2f})")  # fmt: skip
        total = sum(stats.values())
        print("  stage seconds per image: " + ", ".join(f"{k} {v / n:.3f}" for k, v in stats.items())
              + f" (sum {total / n:.3f})")  # fmt: skip
        t0 = time.perf_counter()
        summary = import_bop(cfg(str(base / "pool"), args.workers))
        dt = time.perf_counter() - t0
        print(f"import_bop workers={args.workers}: {len(summary['written'])} images in {dt:.1f} s = "
              f"{len(summary['written']) / dt:.2f} images/s (reading and checking the split included)")  # fmt: skip


if __name__ == "__main__":
    main()

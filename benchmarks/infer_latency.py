"""Per-image inference latency of the MonoGraspNet pipeline, by stage, for the default and the
paper configurations (untrained weights: the timing does not depend on them) and the bundled models.

    python benchmarks/infer_latency.py --configs bundled,bundled_no_normals --threads 1   # the shipped pipelines
    python benchmarks/infer_latency.py --configs bundled --collision-check table+cloud   # with grasp selection
    python benchmarks/infer_latency.py                          # CPU, 240x320, default + paper
    python benchmarks/infer_latency.py --large                  # also 832x1088 (the paper's input)
    python benchmarks/infer_latency.py --configs default --repeats 5 --threads 2
    python benchmarks/infer_latency.py --device cuda            # on a GPU
    python benchmarks/infer_latency.py --configs bundled --contiguous   # NCHW (the default is channels_last)
    python benchmarks/infer_latency.py --configs bundled,runs/final_nn   # a saved pipeline directory too

Configurations:
    * ``default``: heatmap detector on ResNet-18 (stride 4), learned normals on ResNet-18, DWA head
      on ResNet-18 over 112x112x6 crops (radius 24) — graspkit's CPU-friendly defaults;
    * ``paper``: heatmap detector with CenterNet DLA-34 (``HeatmapDetector.PAPER_OPTIONS``), a
      Bae-style normal network with an EfficientNet-B5 encoder (``--paper-normal-backbone``; Bae et
      al. 2021 use EfficientNet-B5), DWA head on Swin-B (``swin_base_paper``: 112x112x6 crops,
      patch size 2, 7x7x1024 stage-4 features);
    * ``bundled`` / ``bundled_no_normals``: the trained pipelines shipped in ``graspkit/assets``
      (MobileNetV3-small detector and normal network, DWA head over 64x64 crops), loaded as
      ``graspkit infer checkpoint=bundled`` loads them, on the bundled sample scene's image when
      its size matches the input (else a synthetic image).

Stages (:mod:`graspkit.infer.timing`): ``detector`` (network + NMS/top-k), ``normals`` (normal
source), ``crops+head`` (RoI crops + head over all keypoints), ``decode`` (representation decode
and host copies), ``total``. Every image gets exactly ``--top-k`` keypoints (score threshold 0),
so configurations are compared at the same number of crops. Prints the median over ``--repeats``
timed passes after ``--warmup`` untimed ones, in milliseconds, batch size 1.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from graspkit.bundled import CHECKPOINT_NAMES as BUNDLED
from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.infer.timing import timed_predict
from graspkit.pipeline.device import resolve_device
from graspkit.pipeline.inputs import InferenceInput, consumed_keys, make_batch
from graspkit.pipeline.pipeline import GraspPipeline, PipelineConfig

STAGE_COLUMNS = (
    ("detector", "detector"),
    ("normals", "normal_source"),
    ("crops+head", "crops_head"),
    ("decode", "decode"),
    ("total", "total"),
)


def pipeline_config(name: str, top_k: int, paper_normal_backbone: str) -> PipelineConfig:
    from graspkit.components.detectors import HeatmapDetector

    common = {
        "representation": {"name": "monograsp"},
        "top_k": top_k,
        "score_threshold": 0.0,
        "crop": {"radius": 24, "size": 112},
    }
    if name == "default":
        return PipelineConfig(
            detector={"name": "heatmap"},
            normal_source={"name": "learned"},
            head={"name": "dwa"},
            backbone={"name": "resnet18"},
            **common,
        )
    if name == "paper":
        return PipelineConfig(
            detector={"name": "heatmap", "options": dict(HeatmapDetector.PAPER_OPTIONS)},
            normal_source={"name": "learned", "options": {"backbone": paper_normal_backbone}},
            head={"name": "dwa"},
            backbone={"name": "swin_base_paper"},
            **common,
        )
    raise SystemExit(f"unknown configuration {name!r} (default, paper)")


def is_checkpoint(name: str) -> bool:
    """Whether ``name`` is a saved pipeline directory (a run or its ``model/``), timed like the bundled ones."""
    from pathlib import Path

    return (Path(name) / "config.json").is_file() or (Path(name) / "model" / "config.json").is_file()


def build_pipeline(name: str, top_k: int, paper_normal_backbone: str) -> GraspPipeline:
    """A configuration of the module docstring; every one detects exactly ``top_k`` keypoints."""
    if name in BUNDLED or is_checkpoint(name):
        from graspkit.bundled import resolve_checkpoint
        from graspkit.train import load_pipeline

        pipeline = load_pipeline(resolve_checkpoint(name))
        pipeline.top_k, pipeline.score_threshold = top_k, 0.0
        return pipeline
    return GraspPipeline.from_config(pipeline_config(name, top_k, paper_normal_backbone))


def bundled_input(height: int, width: int) -> InferenceInput | None:
    """The bundled sample scene's first view as an input, when it is ``height x width``."""
    from graspkit.bundled import resolve
    from graspkit.data.format import load_scene

    view = load_scene(resolve("bundled", "scene")).view(0)
    if view.rgb.shape[:2] != (height, width):
        return None
    return InferenceInput(rgb=view.rgb, intrinsics=view.intrinsics, T_base_from_cam=view.T_base_from_cam,
                          name="bundled scene")  # fmt: skip


def synthetic_input(height: int, width: int, seed: int = 0) -> InferenceInput:
    rng = np.random.default_rng(seed)
    return InferenceInput(
        rgb=rng.integers(0, 256, (height, width, 3), dtype=np.uint8),
        intrinsics=CameraIntrinsics.from_fov(width, height, 50.0),
        T_base_from_cam=se3.look_at((0.0, -0.45, 0.55), (0.0, 0.0, 0.0)),
        name=f"{height}x{width}",
    )


def measure(pipeline: GraspPipeline, inp: InferenceInput, device: torch.device, warmup: int, repeats: int):
    batch = make_batch([inp], consumed_keys(pipeline), device)
    for _ in range(warmup):
        pipeline.predict(batch)
    runs = [timed_predict(pipeline, batch) for _ in range(repeats)]
    pred = runs[-1][0]
    kept = len(pred.grasps[0])
    detections = kept + sum(pred.dropped[0].values())
    return {key: statistics.median(ms[key] for _, ms in runs) for _, key in STAGE_COLUMNS}, detections


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--configs", default="default,paper", help="comma-separated: default, paper")
    ap.add_argument("--large", action="store_true", help="also time 832x1088 inputs")
    ap.add_argument("--sizes", default="240x320", help="comma-separated HxW (before --large)")
    ap.add_argument("--top-k", type=int, default=50, help="keypoints (crops) per image")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--device", default="cpu", help="cpu | cuda | auto")
    ap.add_argument("--paper-normal-backbone", default="efficientnet_b5")
    ap.add_argument("--collision-check", default="none", help="none | table | cloud | table+cloud (in decode)")
    ap.add_argument("--contiguous", action="store_true", help="NCHW networks (GraspPipeline.channels_last = False)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    device = resolve_device(args.device)
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",") if s]
    if args.large:
        sizes.append((832, 1088))
    torch.manual_seed(0)

    header = ["config", "input", "K", *(c for c, _ in STAGE_COLUMNS)]
    rows = []
    for name in [c.strip() for c in args.configs.split(",") if c.strip()]:
        t0 = time.perf_counter()
        pipeline = build_pipeline(name, args.top_k, args.paper_normal_backbone)
        pipeline.collision_check = args.collision_check
        pipeline.channels_last = not args.contiguous
        pipeline.to(device).eval()
        built = time.perf_counter() - t0
        n_params = sum(p.numel() for p in pipeline.parameters()) / 1e6
        print(f"{name}: built in {built:.1f} s, {n_params:.1f} M parameters", flush=True)
        for H, W in sizes:
            inp = (bundled_input(H, W) if name in BUNDLED or is_checkpoint(name) else None) or synthetic_input(H, W)
            ms, k = measure(pipeline, inp, device, args.warmup, args.repeats)
            rows.append([name, f"{H}x{W} ({inp.name})", str(k), *(f"{ms[key]:.1f}" for _, key in STAGE_COLUMNS)])
            print(f"  {H}x{W}: total {ms['total']:.1f} ms", flush=True)

    dev = torch.cuda.get_device_name(device) if device.type == "cuda" else f"cpu, {torch.get_num_threads()} threads"
    print(
        f"\nPer-image latency (ms, median of {args.repeats} after {args.warmup} warm-up; batch 1; {dev}; "
        f"torch {torch.__version__}; collision_check {args.collision_check}; "
        f"{'NCHW' if args.contiguous else 'channels_last'}; default/paper: untrained weights)\n"
    )
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()

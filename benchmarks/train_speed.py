"""Training throughput of the pipeline's stages: images/s (detector, normals) and crops/s (DWA).

Usage::

    .venv/bin/python benchmarks/train_speed.py [--presets quick paper] [--steps 3] [--warmup 1]
        [--threads 1] [--width 320 --height 240] [--device cpu]

For each preset (``graspkit/conf/preset/*.yaml`` on the default components of ``conf/train.yaml``:
``quick`` = resnet18 detector / normal network / DWA backbone on 48 px crops; ``paper`` = DLA-34
detector, EfficientNet-B5 normal network (Bae et al.'s encoder), Swin-B (patch 2) on 112 x 112 x 6
crops) it times full
optimizer steps of the real training stages (:mod:`graspkit.train.stages`: forward, loss,
backward, Adam/AdamW step; for DWA also the crop extraction) on a synthetic batch of the stage's
batch size (detector 2 images, normals 2 (quick) / 4 (paper) images, DWA 32 crops). Images are
``--width x --height`` (the ``graspkit generate`` default 320 x 240; the paper's input is 1088 x 832).
Prints the median seconds per step and the throughput; ``--threads`` sets ``torch.set_num_threads``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from graspkit.config import compose_config, validate_config
from graspkit.pipeline import GraspPipeline
from graspkit.train.config import TrainConfig
from graspkit.train.stages import make_stage


def synthetic_batch(n_images: int, height: int, width: int, n_keypoints: int, rep_fields, stride: int) -> dict:
    """A collated-batch lookalike: random image, unit normals, keypoints, heatmap and field targets."""
    g = torch.Generator().manual_seed(0)
    image = torch.rand((n_images, 3, height, width), generator=g)
    normals = torch.nn.functional.normalize(torch.randn((n_images, 3, height, width), generator=g), dim=1)
    k = max(1, n_keypoints)
    kps = torch.stack([torch.rand((n_images, k), generator=g) * (width - 1),
                       torch.rand((n_images, k), generator=g) * (height - 1)], dim=-1)  # fmt: skip
    mask = torch.zeros((n_images, k), dtype=torch.bool)
    mask.view(-1)[:n_keypoints] = True
    from graspkit.data.heatmaps import render_heatmap_targets

    fields = {}
    for f in rep_fields:
        shape = (n_images, k, *f.shape)
        if f.name == "n_x":
            fields[f.name] = torch.nn.functional.normalize(torch.randn(shape, generator=g), dim=-1)
        elif f.name == "phi":
            fields[f.name] = torch.rand(shape, generator=g) * 3.14
        elif f.name in ("d", "w"):
            fields[f.name] = 0.02 + 0.05 * torch.rand(shape, generator=g)
        else:
            fields[f.name] = torch.rand(shape, generator=g)
    return {
        "image": image,
        "normals": normals,
        "normal_valid": torch.ones((n_images, 1, height, width), dtype=torch.bool),
        "keypoints": kps,
        "keypoint_mask": mask,
        "heatmap": render_heatmap_targets(kps, mask, (height, width), stride),
        "fields": fields,
    }


def time_stage(conf: TrainConfig, pipeline: GraspPipeline, name: str, args) -> tuple[float, float, int, str]:
    """Median seconds per optimizer step, items per second, items per step, unit."""
    stage = make_stage(name, pipeline, conf)
    cfg = conf.train.stage(name)
    stride = int(getattr(pipeline.detector, "stride", conf.data.heatmap_stride))
    if name == "dwa":
        n_img, n_kp = 2, cfg.batch_size
    else:
        n_img, n_kp = cfg.batch_size, 8 * cfg.batch_size
    batch = synthetic_batch(n_img, args.height, args.width, n_kp, pipeline.representation.fields, stride)
    batch = {k: ({kk: vv.to(args.device) for kk, vv in v.items()} if isinstance(v, dict) else v.to(args.device))
             for k, v in batch.items()}  # fmt: skip
    module = stage.module
    pipeline.eval()
    module.train()
    opt_cls = torch.optim.Adam if cfg.optimizer == "adam" else torch.optim.AdamW
    opt = opt_cls(module.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    times, items = [], 0
    for i in range(args.warmup + args.steps):
        t0 = time.perf_counter()
        n_step = 0
        for loss, _, n in stage.losses(batch, module, torch.Generator().manual_seed(i)):
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            n_step += n
        if args.device.startswith("cuda"):
            torch.cuda.synchronize()
        if i >= args.warmup:
            times.append(time.perf_counter() - t0)
            items = n_step
    med = statistics.median(times)
    return med, items / med, items, stage.unit


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["quick", "paper"])
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--stages", nargs="+", default=["detector", "normals", "dwa"])
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)

    rows = []
    for preset in args.presets:
        conf = validate_config(TrainConfig, compose_config("train", [f"preset={preset}"]))
        torch.manual_seed(0)
        pipeline = GraspPipeline.from_config(conf.pipeline_config()).to(args.device)
        nets = {
            "detector": f"{conf.detector.name}/{conf.detector.options.get('backbone', '-')}",
            "normals": f"{conf.normal_source.name}/{conf.normal_source.options.get('backbone', '-')}",
            "dwa": f"{conf.head.name}/{conf.backbone.name} on {pipeline.head.in_chans}x{conf.crop.size}^2 crops",
        }
        for name in args.stages:
            s, rate, n, unit = time_stage(conf, pipeline, name, args)
            rows.append((preset, name, nets[name], n, unit, s, rate))
            print(f"  {preset:6s} {name:8s} {s:8.3f} s/step  {rate:8.2f} {unit}/s", flush=True)

    print(
        f"\nTraining throughput, {args.device}, torch threads {torch.get_num_threads()}, images "
        f"{args.width}x{args.height}, median of {args.steps} steps after {args.warmup} warm-up\n"
    )
    print("| preset | stage | network | items/step | s/step | throughput |")
    print("|---|---|---|---|---|---|")
    for preset, name, net, n, unit, s, rate in rows:
        print(f"| {preset} | {name} | {net} | {n} {unit} | {s:.3f} | {rate:.2f} {unit}/s |")


if __name__ == "__main__":
    main()

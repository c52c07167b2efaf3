"""Where a pipeline's detections land on the single-object protocol's own images: object or table.

The single-object protocol (``graspkit evaluate protocol=single``) executes a method's first
``grasps_per_position`` grasps, best first, and a MonoGraspNet grasp sits at a detected keypoint:
a detection on the bare table is a failed trial whatever the head predicts there. This renders
the protocol's observations exactly as ``graspkit evaluate`` does (same objects, poses, cameras,
styles and render seeds for the given overrides), runs each checkpoint's detector with the
pipeline's ``top_k`` / ``score_threshold``, and prints per material class of the object:

* ``top-1 on object``: images whose best detection lies on the object's pixels;
* ``top-k on object``: of the first ``k`` detection slots (``k = grasps_per_position``), the share
  that holds a detection on the object (an empty slot counts as off the object, as a missing
  trial counts as a failure);
* ``dets``: detections per image above the threshold.

It is an upper bound of the detector's share of the protocol's success, measured without the
physics (seconds instead of minutes), so detector changes can be compared before an evaluation.

    python benchmarks/detection_placement.py bundled_no_normals runs/det/model -- \\
        single.positions=1 'single.style_splits=[seen]' single.materials=null
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np
import torch


def render_protocol_images(overrides: list[str]) -> list[dict[str, Any]]:
    """The single-object protocol's observations for ``overrides`` (of ``graspkit evaluate``):
    one dict per cell with ``rgb (H, W, 3) uint8``, ``instance (H, W)`` and ``material``."""
    from hydra import compose, initialize_config_module

    import graspkit.eval.protocols.single as single
    from graspkit.config import validate_config
    from graspkit.config.store import register_component_configs
    from graspkit.eval.protocols.config import EvaluateConfig

    register_component_configs()
    with initialize_config_module("graspkit.conf", version_base=None):
        cfg = compose(
            "evaluate", overrides=["protocol=single", "method=depth_sensor", "analytic.enabled=false", *overrides]
        )
    conf = validate_config(EvaluateConfig, cfg)
    seen: list[dict[str, Any]] = []

    class Recorder:  # a method that records what it is shown and predicts nothing
        name = "recorder"
        consumes = ("rgb",)

        def predict_grasps(self, batch: Any) -> list[Any]:
            from graspkit.core.grasps import GraspSet

            return [GraspSet(poses=np.zeros((0, 4, 4)), widths=np.zeros(0), frame="base")]

    observe = single.observe

    def recording_observe(*args: Any, **kwargs: Any) -> Any:
        obs = observe(*args, **kwargs)
        [placed] = obs.objects
        seen.append({"rgb": obs.rgb, "instance": np.asarray(obs.render.instance), "material": placed.model.material})
        return obs

    single.observe = recording_observe
    try:
        single.run_single_protocol(conf, Recorder())
    finally:
        single.observe = observe
    return seen


def placement(
    checkpoint: str, images: list[dict[str, Any]], k: int, threshold: float | None = None, nms_kernel: int | None = None
) -> dict[str, dict[str, float]]:
    """Per material class (and ``overall``): ``top1``, ``topk`` on-object shares and ``dets``
    (``threshold``, ``nms_kernel``: instead of the pipeline's ``score_threshold`` / the detector's window)."""
    from graspkit.bundled import resolve_checkpoint
    from graspkit.pipeline.checkpoint import load_pipeline

    pipe = load_pipeline(resolve_checkpoint(checkpoint)).eval()
    if nms_kernel is not None:
        pipe.detector.nms_kernel = int(nms_kernel)
    rows: dict[str, list[tuple[float, float, float]]] = {}
    for im in images:
        rgb = torch.from_numpy(im["rgb"].astype(np.float32) / 255.0).permute(2, 0, 1)[None]
        thr = pipe.score_threshold if threshold is None else threshold
        [det] = pipe.detector.detect(rgb, top_k=pipe.top_k, threshold=thr)
        uv = det.keypoints.numpy()
        H, W = im["instance"].shape
        u = np.clip(np.rint(uv[:, 0]).astype(int), 0, W - 1)
        v = np.clip(np.rint(uv[:, 1]).astype(int), 0, H - 1)
        on = im["instance"][v, u] > 0
        row = (float(on[:1].sum()), float(on[:k].sum()) / k, float(len(uv)))
        for key in ("overall", im["material"]):
            rows.setdefault(key, []).append(row)
    return {c: dict(zip(("top1", "topk", "dets"), np.mean(r, axis=0).tolist(), strict=True)) | {"n": len(r)}
            for c, r in rows.items()}  # fmt: skip


def main() -> None:
    argv = sys.argv[1:]
    overrides = argv[argv.index("--") + 1 :] if "--" in argv else []
    argv = argv[: argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", help="pipeline directories, or bundled / bundled_no_normals")
    ap.add_argument("--k", type=int, default=5, help="detection slots counted (the protocol's grasps_per_position)")
    ap.add_argument(
        "--threshold",
        type=float,
        nargs="*",
        default=[None],
        help="detection score thresholds to try (default: each pipeline's score_threshold)",
    )
    ap.add_argument(
        "--nms-kernel",
        type=int,
        nargs="*",
        default=[None],
        help="NMS windows (cells) to try (default: each detector's own)",
    )
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    images = render_protocol_images(overrides)
    print(f"{len(images)} single-protocol images ({' '.join(overrides) or 'default protocol'})\n")
    head = f"| checkpoint | threshold | NMS window | class | images | top-1 on object | top-{args.k} on object | dets |"
    print(head + "\n" + "|---" * 8 + "|")
    for ckpt in args.checkpoints:
        for thr in args.threshold:
            for nms in args.nms_kernel:
                res = placement(ckpt, images, args.k, thr, nms)
                t = "pipeline's" if thr is None else f"{thr:g}"
                n = "detector's" if nms is None else str(nms)
                for c in ("overall", "normal", "transparent", "reflective"):
                    if c in res:
                        r = res[c]
                        cells = f"{r['n']} | {r['top1']:.3f} | {r['topk']:.3f} | {r['dets']:.1f}"
                        print(f"| {ckpt} | {t} | {n} | {c} | {cells} |")


if __name__ == "__main__":
    main()

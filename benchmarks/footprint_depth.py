"""Contact depth from the object's footprint on the known table: how good a geometric cue would be.

A robot that knows ``T_base_from_cam`` and the table plane knows the 3-D point of every table pixel.
An object standing on the table touches it at its foot, and for an upright object the points of
its silhouette above a foot pixel lie on the vertical line through that foot point. So a contact
``P1`` on such a silhouette has a depth that follows from where the object's mask, followed down
the image from the keypoint, meets the table:

1. the image direction of "down" at pixel ``p`` points away from the vertical vanishing point
   ``v ~ K R^T up`` (``R`` the camera-to-base rotation; exact and depth-free; straight down the
   image rows where the vertical vanishes at infinity);
2. walk from ``p`` in that direction, pixel by pixel, while the pixels belong to the object (gaps
   up to ``--gap`` px are bridged); the last one is the foot pixel ``f``;
3. ``F`` = the ray of ``f`` met with the table plane; ``P1`` = the point of the keypoint's ray
   closest to the vertical line ``F + h up`` (least squares in ``t, h``; exact when consistent); its
   camera z is the estimate.

The object's mask is either the ground truth (``instance == the keypoint's object``: the cue's
ceiling) or, with ``--checkpoint``, the pipeline's own: pixels where its dense depth map stands more
than ``--min-height`` above the table plane (what a pipeline has at inference). Printed: the signed
error (positive = too deep) median, the MAE, the shares within 1 and 2 cm, for the footprint
estimates and, with a checkpoint, for the pipeline's own contact depth at the same keypoints.

With ``--normal-mask DEG`` and a checkpoint that has a normal source, one more mask is tried: the
pixels whose predicted normal is more than ``DEG`` degrees from the table's normal
(:func:`normal_mask`; an object's sides stand at about 90 degrees, the table at 0), printed with its
IoU against the ground-truth object pixels. ``--material CLASS`` keeps only the contacts of objects
of one material class (``normal``, ``reflective``, ``transparent``).

What a predicted mask would have to be: ``--mask-stride N [N ...]`` adds the ground-truth mask of
all objects (any object pixel, not the keypoint's instance: what a foreground network predicts)
at stride ``N`` px (:func:`coarse_mask`: a cell is object where any of its pixels is, then
nearest-upsampled). ``--combine CM`` (with a checkpoint) adds, for each footprint row, the
combination a pipeline could decode (:func:`combine_depths`): the footprint estimate where it
exists and lies within ``CM`` cm of the head's contact depth, the head's elsewhere.

With ``--flip`` (and a checkpoint) the head's own contact depth is also read from its maps of the
mirrored image (flipped left to right, its table-plane depth channel likewise; the maps flipped
back) and from the mean of both maps: test-time flip averaging (the head was never trained on
mirrored images).

    python benchmarks/footprint_depth.py data/up_test --checkpoint bundled_no_normals
    python benchmarks/footprint_depth.py data/up_test --checkpoint bundled --normal-mask 30 --material normal
    python benchmarks/footprint_depth.py data/up_test --checkpoint bundled --mask-stride 1 2 4 8 --combine 3
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from graspkit.data import MATERIAL_CLASSES
from graspkit.pipeline.footprint import combine_depths, down_directions, foot_pixels, footprint_depth

__all__ = ["coarse_mask", "combine_depths", "down_directions", "foot_pixels", "footprint_depth", "normal_mask"]


def normal_mask(normals: np.ndarray, T: np.ndarray, up: np.ndarray, degrees: float) -> np.ndarray:
    """``(H, W)`` bool: pixels whose normal ``normals (3, H, W)`` (camera frame, any length > 0) lies
    more than ``degrees`` from the table normal ``up`` (base frame), i.e. not the table; pixels with
    a zero normal are not in the mask."""
    n = np.asarray(normals, dtype=np.float64)
    length = np.linalg.norm(n, axis=0)
    up_cam = T[:3, :3].T @ up  # base -> camera
    cos = np.einsum("chw,c->hw", n, up_cam / np.linalg.norm(up_cam)) / np.where(length > 0, length, 1.0)
    return (length > 0) & (cos < np.cos(np.deg2rad(degrees)))


def coarse_mask(mask: np.ndarray, stride: int) -> np.ndarray:
    """``(H, W)`` bool ``mask`` at ``stride`` px: each ``stride x stride`` cell (from the top-left,
    the last ones clipped at the border) is True where any of its pixels is, upsampled by nearest
    neighbour to ``(H, W)``. ``stride=1`` returns a copy."""
    m = np.asarray(mask, dtype=bool)
    if stride < 1:
        raise ValueError(f"coarse_mask: stride must be >= 1 px, got {stride}")
    H, W = m.shape
    h, w = -(-H // stride), -(-W // stride)
    padded = np.zeros((h * stride, w * stride), dtype=bool)
    padded[:H, :W] = m
    cells = padded.reshape(h, stride, w, stride).any(axis=(1, 3))
    return np.repeat(np.repeat(cells, stride, axis=0), stride, axis=1)[:H, :W]


def summary(err: np.ndarray, total: int) -> str:
    e = err[np.isfinite(err)]
    if not len(e):
        return f"- | - | - | - | 0 of {total}"
    return (f"{np.median(e) * 100:+.2f} | {np.mean(np.abs(e)) * 100:.2f} | {np.mean(np.abs(e) < 0.01):.3f} | "
            f"{np.mean(np.abs(e) < 0.02):.3f} | {len(e)} of {total}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", help="dataset root (graspkit generate's output_dir)")
    ap.add_argument("--checkpoint", default=None, help="a pipeline directory, or bundled / bundled_no_normals")
    ap.add_argument("--images", type=int, default=24, help="images, evenly spaced over the dataset")
    ap.add_argument("--gap", type=int, default=2, help="mask gaps (px) a walk bridges")
    ap.add_argument("--min-height", type=float, default=0.01, help="m above the table: the predicted mask")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--normal-mask",
        type=float,
        default=None,
        metavar="DEG",
        help="also the mask of pixels whose predicted normal is > DEG from the table's (a normal source)",
    )
    ap.add_argument("--mask-stride", type=int, nargs="+", default=[], metavar="N",
                    help="also the ground-truth mask of all objects at these strides (px)")  # fmt: skip
    ap.add_argument("--combine", type=float, default=None, metavar="CM",
                    help="with a checkpoint: also each footprint combined with the head within CM cm")  # fmt: skip
    ap.add_argument("--flip", action="store_true",
                    help="with a checkpoint: also the head's depth from the mirrored image and the mean")  # fmt: skip
    ap.add_argument("--material", default=None, choices=list(MATERIAL_CLASSES),
                    help="only the contacts of objects of this material class")  # fmt: skip
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from graspkit.bundled import resolve_checkpoint
    from graspkit.components.dense import plane_depth_at_keypoints
    from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes

    pipe = None
    if args.checkpoint:
        from graspkit.pipeline.checkpoint import load_pipeline

        pipe = load_pipeline(resolve_checkpoint(args.checkpoint)).eval()
    if args.combine is not None and pipe is None:
        raise SystemExit("--combine needs --checkpoint (the head's contact depth)")
    if args.flip and (pipe is None or not pipe.dense_head):
        raise SystemExit("--flip needs --checkpoint with a dense head (its maps are flipped back)")
    if any(st < 1 for st in args.mask_stride):
        raise SystemExit(f"--mask-stride: strides must be >= 1 px, got {args.mask_stride}")
    if args.normal_mask is not None and (pipe is None or not pipe.normal_source.produces):
        raise SystemExit("--normal-mask needs --checkpoint with a normal source (e.g. bundled)")
    ds = GraspSceneDataset(args.root, representation=pipe.representation if pipe else "monograsp")
    up = np.array([0.0, 0.0, 1.0])
    rows: dict[str, list[np.ndarray]] = {}
    ious: list[float] = []
    for i in range(0, len(ds), max(1, len(ds) // args.images))[: args.images]:
        item = ds[i]
        keep = np.ones(len(item["keypoints"]), dtype=bool)
        if args.material is not None:
            keep = item["material"].numpy() == MATERIAL_CLASSES.index(args.material)
        if not keep.any():
            continue
        uv = item["keypoints"].numpy().astype(np.float64)[keep]
        d_true = item["fields"]["d"].numpy().reshape(-1).astype(np.float64)[keep]
        inst = item["instance"].numpy().reshape(item["instance"].shape[-2:])
        H, W = inst.shape
        K = item["K"].numpy().astype(np.float64)
        T = item["T_base_from_cam"].numpy().astype(np.float64)
        down = down_directions(uv, K, T, up)
        # the keypoint's object: the instance at its pixel, else the nearest object pixel within 3 px
        ui = np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1)
        vi = np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1)
        obj = inst[vi, ui].copy()
        offs = [(du, dv) for r in range(1, 4) for du in range(-r, r + 1) for dv in range(-r, r + 1)]
        for k in np.flatnonzero(obj == 0):
            for du, dv in offs:
                o = inst[np.clip(vi[k] + dv, 0, H - 1), np.clip(ui[k] + du, 0, W - 1)]
                if o > 0:
                    obj[k] = o
                    break
        gt_masks = (inst[None] == obj[:, None, None]) & (obj[:, None, None] > 0)
        estimates = {"footprint, ground-truth mask": footprint_depth(uv, foot_pixels(uv, down, gt_masks, args.gap),
                                                                     K, T, up)}  # fmt: skip
        for st in args.mask_stride:
            m = np.broadcast_to(coarse_mask(inst > 0, st), (len(uv), H, W))
            estimates[f"footprint, all-object mask at stride {st}"] = footprint_depth(
                uv, foot_pixels(uv, down, m, args.gap), K, T, up
            )
        if pipe is not None:
            batch = collate_grasp_scenes([item])
            kps = batch["keypoints"][batch["keypoint_mask"]][torch.from_numpy(keep)]
            idx = torch.zeros(len(kps), dtype=torch.long)
            with torch.no_grad():
                fields, _ = pipe.keypoint_fields(batch, kps, idx)
                head_d = fields["d"].reshape(-1).double().numpy()
                rows.setdefault(f"{args.checkpoint}: its contact depth", []).append(head_d - d_true)
                normal_out = pipe.normal_maps(batch)
                out = pipe.dense_maps(batch, normal_out)
                if args.flip:
                    mirrored = {**batch, "image": batch["image"].flip(-1)}
                    x = pipe.head_input(mirrored["image"], pipe.normal_maps(mirrored))
                    back = {k: v.flip(-1) for k, v in pipe.head(x, pipe.plane_depth(batch).flip(-1)).items()}
                    at_kp = plane_depth_at_keypoints(batch, kps, idx, height=pipe.table_height)
                    for label, maps in (("mirrored image", back),
                                        ("mean of both", {k: (out[k] + back[k]) / 2 for k in out})):  # fmt: skip
                        d_f = pipe.head.at_pixels(maps, kps, idx, at_kp)["d"].reshape(-1).double().numpy()
                        rows.setdefault(f"{args.checkpoint}: its contact depth, {label}", []).append(d_f - d_true)
                vs, us = np.mgrid[0:H, 0:W]
                px = torch.as_tensor(np.stack([us.ravel(), vs.ravel()], axis=1), dtype=torch.float32)
                pidx = torch.zeros(len(px), dtype=torch.long)
                at = plane_depth_at_keypoints(batch, px, pidx, height=pipe.table_height)
                name = pipe.head.depth_fields[0]
                depth = pipe.head.at_pixels({name: out[name]}, px, pidx, at, fields=(name,))[name]
            depth = depth.double().numpy().reshape(H, W)
            plane = at.double().numpy().reshape(H, W)
            # height above the table of each pixel's predicted point: along its ray, (1 - depth/plane) of the camera's
            cam_h = float(T[:3, 3] @ up)
            pred_mask = (plane > 0) & ((1.0 - depth / np.where(plane > 0, plane, 1.0)) * cam_h > args.min_height)
            est = footprint_depth(uv, foot_pixels(uv, down, np.broadcast_to(pred_mask, (len(uv), H, W)), args.gap),
                                  K, T, up)  # fmt: skip
            estimates["footprint, predicted mask"] = est
            if args.normal_mask is not None:
                nm = normal_mask(normal_out["normals"][0].double().numpy(), T, up, args.normal_mask)
                ious.append(float((nm & (inst > 0)).sum() / max((nm | (inst > 0)).sum(), 1)))
                est = footprint_depth(uv, foot_pixels(uv, down, np.broadcast_to(nm, (len(uv), H, W)), args.gap),
                                      K, T, up)  # fmt: skip
                estimates[f"footprint, normal-map mask (> {args.normal_mask:g} deg)"] = est
        for name, est in estimates.items():
            rows.setdefault(name, []).append(est - d_true)
        if args.combine is not None:
            for name, est in estimates.items():
                rows.setdefault(f"{name} + head within {args.combine:g} cm", []).append(
                    combine_depths(est, head_d, args.combine / 100.0) - d_true
                )
    n = sum(len(e) for e in next(iter(rows.values())))
    which = f" of {args.material} objects" if args.material else ""
    print(f"{args.root}: {n} labelled keypoints{which}")
    if ious:
        print(f"normal-map mask: IoU with the ground-truth object pixels {np.mean(ious):.2f} "
              f"(mean of {len(ious)} images)")  # fmt: skip
    print("| contact depth | median error (cm) | MAE (cm) | within 1 cm | within 2 cm | keypoints |")
    print("|---|---|---|---|---|---|")
    for name, errs in rows.items():
        print(f"| {name} | {summary(np.concatenate(errs), n)} |")


if __name__ == "__main__":
    main()

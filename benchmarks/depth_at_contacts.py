"""Depth at the labelled contacts: how close a stride-s depth map, read at the keypoints, can be.

A contact ``P1`` usually lies on the object's silhouette as the camera sees it, where a depth map
at stride ``s`` mixes the object with the table behind it. For a dataset root this prints the
error of the contact depth ``d`` (the keypoint's label, camera z in m) against

* ``true map, bilinear``: the *ground-truth* depth image sampled at the cell centres
  ``(j s, i s)`` and read bilinearly at the keypoint, as the dense head reads its maps: the
  ceiling of any dense depth map at that stride;
* ``true map, nearest object cell``: the ground-truth depth of the nearest of the four cells
  around the keypoint that lies on an object;
* with ``--checkpoint``: the pipeline's own depth at the ground-truth keypoints
  (:meth:`GraspPipeline.keypoint_fields`, the contact map when the dense head has
  ``contact_depth``), and its dense map read bilinearly.

Figures: median signed error (cm, positive = too deep), share within 1 and 2 cm, MAE (cm).
``--by-family`` also prints each row per object family (a keypoint's object, from the scene's
manifest): where the error is a family's bias (a shape the head regresses towards its training
families) rather than noise; e.g. on upright scenes of the held-out families
(``graspkit generate ... object_split=unfamiliar``).

``--by-height`` prints each row per band of the contact's true height above the table (``P1``
from the labelled depth along the keypoint's ray, base frame ``z``; :func:`contact_heights`), the
correlation of that height with each row's signed error (a head that regresses towards the
training objects' heights puts high contacts too deep and low ones too near), and the correlation
of the row's *own* contact height (its estimate's, what a pipeline knows at inference) with its
error: near zero, no recalibration by the estimated height can undo the bias.

    python benchmarks/depth_at_contacts.py data/tc_test --stride 8 --checkpoint bundled_no_normals
    python benchmarks/depth_at_contacts.py data/upu_test --checkpoint bundled_no_normals --by-family
    python benchmarks/depth_at_contacts.py data/up_test --checkpoint bundled_no_normals --by-height
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from graspkit.core import CameraIntrinsics, se3


def bilinear(cells: np.ndarray, uv: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear reading of a ``(h, w)`` cell map at pixels ``uv (K, 2)``, and the four corners ``(K, 4)``."""
    x, y = uv[:, 0] / s, uv[:, 1] / s
    x0 = np.clip(np.floor(x).astype(int), 0, cells.shape[1] - 2)
    y0 = np.clip(np.floor(y).astype(int), 0, cells.shape[0] - 2)
    fx, fy = np.clip(x - x0, 0, 1), np.clip(y - y0, 0, 1)
    c = np.stack([cells[y0, x0], cells[y0, x0 + 1], cells[y0 + 1, x0], cells[y0 + 1, x0 + 1]], axis=1)
    w = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
    return (c * w).sum(axis=1), c


HEIGHT_BANDS_CM = (0, 3, 6, 9, 12, 16, 30)
"""Edges (cm above the table) of ``--by-height``'s bands."""


def contact_heights(
    uv: np.ndarray, d: np.ndarray, intrinsics: CameraIntrinsics, T_base_from_cam: np.ndarray
) -> np.ndarray:
    """``(K,)`` m: the base-frame ``z`` of the contact at pixel ``uv (K, 2)`` whose camera z-depth is
    ``d (K,)`` (:meth:`CameraIntrinsics.unproject`, then :func:`graspkit.core.se3.transform_points`;
    the table top is ``z = 0``); NaN where ``d`` is not finite."""
    d = np.asarray(d, np.float64)
    out = np.full(len(d), np.nan)
    ok = np.isfinite(d)
    points = intrinsics.unproject(np.asarray(uv, np.float64)[ok], d[ok])
    out[ok] = se3.transform_points(np.asarray(T_base_from_cam, np.float64), points)[:, 2]
    return out


def summary(err: np.ndarray) -> str:
    e = err[np.isfinite(err)]
    return (f"{np.median(e) * 100:+.2f} | {np.mean(np.abs(e) < 0.01):.3f} | {np.mean(np.abs(e) < 0.02):.3f} | "
            f"{np.mean(np.abs(e)) * 100:.2f} | {len(e)}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", help="dataset root (graspkit generate's output_dir)")
    ap.add_argument("--stride", type=int, default=8, help="map stride in image pixels (8: the CPU recipe's)")
    ap.add_argument("--images", type=int, default=24, help="images, evenly spaced over the dataset")
    ap.add_argument("--checkpoint", default=None, help="a pipeline directory, or bundled / bundled_no_normals")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--by-family", action="store_true", help="also each row per object family")
    ap.add_argument("--by-height", action="store_true", help="also each row per band of the contact's height")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from graspkit.bundled import resolve_checkpoint
    from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes

    pipe = None
    if args.checkpoint:
        from graspkit.pipeline.checkpoint import load_pipeline

        pipe = load_pipeline(resolve_checkpoint(args.checkpoint)).eval()
    ds = GraspSceneDataset(args.root, representation=pipe.representation if pipe else "monograsp")
    s = args.stride
    rows: dict[str, list[np.ndarray]] = {}
    families: list[np.ndarray] = []
    images: list[tuple[Any, ...]] = []  # per image: keypoints, labelled depths, intrinsics, T_base_from_cam
    for i in range(0, len(ds), max(1, len(ds) // args.images))[: args.images]:
        item = ds[i]
        uv = item["keypoints"].numpy().astype(np.float64)
        if not len(uv):
            continue
        manifest = json.loads((Path(item["scene_dir"]) / "manifest.json").read_text())
        names = np.array([o["family"] for o in manifest["objects"]])
        families.append(names[item["object_index"].numpy().reshape(-1)])
        d_true = item["fields"]["d"].numpy().reshape(-1).astype(np.float64)
        depth = item["depth"][0].numpy().astype(np.float64)
        intrinsics = CameraIntrinsics.from_K(item["K"].numpy(), depth.shape[1], depth.shape[0])
        images.append((uv, d_true, intrinsics, item["T_base_from_cam"].numpy()))
        on_obj = (item["instance"].numpy() > 0)[::s, ::s]
        bil, corners = bilinear(depth[::s, ::s], uv, s)
        _, obj_corner = bilinear(on_obj.astype(np.float64), uv, s)
        corner_obj = np.where(obj_corner > 0.5, corners, np.nan)
        centre = np.stack([uv[:, 0] / s, uv[:, 1] / s], axis=1)
        offs = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=np.float64)
        base = np.floor(centre)
        dist = np.linalg.norm(base[:, None, :] + offs[None] - centre[:, None, :], axis=-1)
        dist = np.where(np.isfinite(corner_obj), dist, np.inf)
        nearest = corner_obj[np.arange(len(uv)), np.argmin(dist, axis=1)]
        rows.setdefault("true map, bilinear", []).append(bil - d_true)
        rows.setdefault("true map, nearest object cell", []).append(nearest - d_true)
        if pipe is not None:
            batch = collate_grasp_scenes([item])
            kps = batch["keypoints"][batch["keypoint_mask"]]
            idx = torch.zeros(len(kps), dtype=torch.long)
            with torch.no_grad():
                fields, _ = pipe.keypoint_fields(batch, kps, idx)
                rows.setdefault(f"{args.checkpoint}: keypoint fields", []).append(
                    fields["d"].reshape(-1).double().numpy() - d_true
                )
                if getattr(pipe, "dense_head", False):
                    from graspkit.components.dense import plane_depth_at_keypoints

                    out = pipe.dense_maps(batch, pipe.normal_maps(batch))
                    at_kp = plane_depth_at_keypoints(batch, kps, idx, height=pipe.table_height)
                    dense = pipe.head.at_pixels({"d": out["d"]}, kps, idx, at_kp, fields=("d",))["d"]
                    rows.setdefault(f"{args.checkpoint}: dense map, bilinear", []).append(
                        dense.reshape(-1).double().numpy() - d_true
                    )
    print(f"{args.root}: stride {s} px")
    print("| depth read at the keypoint | median error (cm) | within 1 cm | within 2 cm | MAE (cm) | keypoints |")
    print("|---|---|---|---|---|---|")
    for name, errs in rows.items():
        print(f"| {name} | {summary(np.concatenate(errs))} |")
    if args.by_family:
        fam = np.concatenate(families)
        print("\n| family | depth read at the keypoint | median error (cm) | within 1 cm | within 2 cm | MAE (cm) | "
              "keypoints |")  # fmt: skip
        print("|---|---|---|---|---|---|---|")
        for f in sorted(set(fam.tolist())):
            for name, errs in rows.items():
                print(f"| {f} | {name} | {summary(np.concatenate(errs)[fam == f])} |")
    if args.by_height:
        h = np.concatenate([contact_heights(*image) for image in images]) * 100.0
        print("\n| contact height (cm) | depth read at the keypoint | median error (cm) | within 1 cm | within 2 cm | "
              "MAE (cm) | keypoints |")  # fmt: skip
        print("|---|---|---|---|---|---|---|")
        for lo, hi in itertools.pairwise(HEIGHT_BANDS_CM):
            band = (h >= lo) & (h < hi)
            for name, errs in rows.items():
                print(f"| {lo}-{hi} | {name} | {summary(np.concatenate(errs)[band])} |")
        for name, errs in rows.items():
            e = np.concatenate(errs)
            ok = np.isfinite(e)
            # the height of the row's own estimate (what a pipeline knows at inference) against its error
            own = np.concatenate([contact_heights(uv, d + err, intrinsics, T)
                                  for (uv, d, intrinsics, T), err in zip(images, errs, strict=True)])  # fmt: skip
            r_true, r_own = np.corrcoef(h[ok], e[ok])[0, 1], np.corrcoef(own[ok], e[ok])[0, 1]
            print(
                f"correlation with the error, {name}: of the true contact height {r_true:+.2f}, "
                f"of the estimate's own height {r_own:+.2f}"
            )


if __name__ == "__main__":
    main()

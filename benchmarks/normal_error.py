"""How far a pipeline's normal map is from the ground truth, by image region: a probe of the normal source.

For evenly spaced images of a generated dataset, the angle (degrees) between the normal source's
map and the ground-truth normal map (``graspkit.eval.metrics.vector_angle_deg``, both camera frame)
at every pixel with a valid ground-truth normal, summarised over four regions:

- ``objects``: pixels of any object instance;
- ``object interior``: object pixels at least ``--erosion`` px inside their silhouette (edges,
  where a map at reduced resolution blurs object and table, left out);
- ``table``: pixels of no object (the platform and the floor);
- ``labelled keypoints``: the dataset's keypoint pixels (rounded), the contacts a head reads.

Printed per region: the mean and median angle, the share within 20 degrees and the pixel count;
where the source also predicts a concentration (``kappa``), its mean there. This is the probe
behind the README's normal-network figures (59 -> 40 deg on the objects of ``data/up_test``).

    python benchmarks/normal_error.py data/up_test --checkpoint bundled
"""

from __future__ import annotations

import argparse

import numpy as np

REGIONS = ("objects", "object interior", "table", "labelled keypoints")


def region_masks(instance: np.ndarray, valid: np.ndarray, keypoints: np.ndarray, erosion: int) -> dict[str, np.ndarray]:
    """``{region: (H, W) bool}`` of :data:`REGIONS`, each within ``valid``.

    Args:
        instance: ``(H, W)`` instance ids, ``0`` = no object.
        valid: ``(H, W)`` bool, pixels with a ground-truth normal.
        keypoints: ``(N, 2)`` pixel ``(u, v)`` (column, row), rounded to the nearest pixel and
            clipped to the image.
        erosion: object pixels within this many pixels (4-connected steps) of a non-object pixel
            are not ``object interior``.
    """
    from scipy.ndimage import binary_erosion

    obj = instance > 0
    interior = binary_erosion(obj, iterations=erosion) if erosion > 0 else obj
    kp = np.zeros_like(obj)
    if len(keypoints):
        H, W = obj.shape
        u = np.clip(np.round(keypoints[:, 0]).astype(int), 0, W - 1)
        v = np.clip(np.round(keypoints[:, 1]).astype(int), 0, H - 1)
        kp[v, u] = True
    return {"objects": obj & valid, "object interior": interior & valid, "table": ~obj & valid,
            "labelled keypoints": kp & valid}  # fmt: skip


def pixel_angles(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``(H, W)`` angle in degrees between ``pred (3, H, W)`` and ``gt (3, H, W)`` where ``valid`` and
    both are non-zero; NaN elsewhere."""
    from graspkit.eval.metrics import vector_angle_deg

    a, b = pred.reshape(3, -1).T, gt.reshape(3, -1).T
    ok = valid.reshape(-1) & (np.abs(a).sum(1) > 0) & (np.abs(b).sum(1) > 0)
    out = np.full(ok.shape, np.nan)
    out[ok] = vector_angle_deg(a[ok].astype(np.float64), b[ok].astype(np.float64))
    return out.reshape(valid.shape)


def summary(angles: np.ndarray) -> str:
    """``mean | median | within 20 deg | n`` of the finite ``angles`` (degrees)."""
    a = angles[np.isfinite(angles)]
    if not len(a):
        return "- | - | - | 0"
    return f"{a.mean():.1f} | {np.median(a):.1f} | {np.mean(a < 20.0):.2f} | {len(a)}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", help="dataset root (graspkit generate's output_dir)")
    ap.add_argument("--checkpoint", default="bundled", help="a pipeline directory with a normal source, or bundled")
    ap.add_argument("--images", type=int, default=24, help="images, evenly spaced over the dataset")
    ap.add_argument("--erosion", type=int, default=3, help="px: the object interior's margin")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    from graspkit.bundled import resolve_checkpoint
    from graspkit.core.errors import ConfigError
    from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
    from graspkit.pipeline.checkpoint import load_pipeline

    pipe = load_pipeline(resolve_checkpoint(args.checkpoint)).eval()
    if "normals" not in pipe.normal_source.produces:
        raise ConfigError(f"{args.checkpoint}: its normal source produces {pipe.normal_source.produces}, no normal map")
    ds = GraspSceneDataset(args.root, representation=pipe.representation)
    angles: dict[str, list[np.ndarray]] = {r: [] for r in REGIONS}
    kappas: dict[str, list[np.ndarray]] = {r: [] for r in REGIONS}
    for i in range(0, len(ds), max(1, len(ds) // args.images))[: args.images]:
        item = ds[i]
        batch = collate_grasp_scenes([item])
        with torch.no_grad():
            out = pipe.normal_maps(batch)
        valid = batch["normal_valid"][0, 0].numpy().astype(bool)
        inst = item["instance"].numpy().reshape(valid.shape)
        ang = pixel_angles(out["normals"][0].double().numpy(), batch["normals"][0].double().numpy(), valid)
        kappa = out["kappa"][0, 0].double().numpy() if "kappa" in out else None
        for region, mask in region_masks(inst, valid, item["keypoints"].numpy(), args.erosion).items():
            angles[region].append(ang[mask])
            if kappa is not None:
                kappas[region].append(kappa[mask])
    print(f"{args.root}, {args.checkpoint}: angle (deg) between the normal map and the ground truth")
    has_kappa = any(len(v) for v in kappas.values())
    print("| region | mean | median | within 20 deg | pixels |" + (" mean kappa |" if has_kappa else ""))
    print("|---|---|---|---|---|" + ("---|" if has_kappa else ""))
    for region in REGIONS:
        row = f"| {region} | {summary(np.concatenate(angles[region]))} |"
        if has_kappa:
            row += f" {np.concatenate(kappas[region]).mean():.2f} |"
        print(row)


if __name__ == "__main__":
    main()

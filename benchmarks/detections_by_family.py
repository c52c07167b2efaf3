"""Where a detector fires on each object family: near the family's labelled contacts, or elsewhere on it.

A MonoGraspNet detection becomes a grasp at its pixel, so a detection on an object but away from
every labelled contact of that object is a grasp the labels do not support (on a kettle whose
body is wider than the hand opens: a grasp around the body). For each view of a dataset root this
runs a checkpoint's detector (its ``top_k`` and ``score_threshold``), finds the object under each
detection (the view's instance mask) and the distance to that object's nearest valid labelled
keypoint, and prints per family (from the scene manifests):

* ``labels found``: the share of the family's valid labelled keypoints with a detection within
  ``--radius`` px (the recall of the ladder's detector rung, whose ground-truth fields need a label
  within ``oracle_radius`` = 4 px);
* ``on it``: detections on the family's pixels, and the share of them within ``--radius`` px of a
  label of the same object (precision on the object);
* the same two for the first five detections by score (``top-5``, the slots a single-object
  position executes before ranking).

    python benchmarks/detections_by_family.py data/upu_test data/up_test --checkpoint bundled_no_normals
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class FamilyCounts:
    """Counts per family name, summed over views (:func:`count_view`)."""

    labels: Counter = field(default_factory=Counter)
    labels_found: Counter = field(default_factory=Counter)
    on: Counter = field(default_factory=Counter)
    on_near: Counter = field(default_factory=Counter)
    top_on: Counter = field(default_factory=Counter)
    top_near: Counter = field(default_factory=Counter)


def count_view(
    counts: FamilyCounts,
    detections: np.ndarray,
    instance: np.ndarray,
    families: list[str],
    keypoints: np.ndarray,
    valid: np.ndarray,
    object_index: np.ndarray,
    radius: float = 4.0,
    top: int = 5,
) -> None:
    """Add one view to ``counts``.

    Args:
        detections: ``(D, 2)`` px ``(u, v)``, best score first.
        instance: ``(H, W)`` int, ``0`` the table, ``i > 0`` the object ``families[i - 1]``.
        families: the family of each object of the scene, in manifest order.
        keypoints: ``(K, 2)`` px labelled keypoints; ``valid (K,)`` bool; ``object_index (K,)`` the
            object (0-based, manifest order) of each.
        radius: px, "near" a label.
        top: the first detections counted as ``top_*``.

    Raises:
        ValueError: shapes that disagree, or an instance id without a manifest object.
    """
    det = np.asarray(detections, dtype=np.float64).reshape(-1, 2)
    kp = np.asarray(keypoints, dtype=np.float64).reshape(-1, 2)
    ok = np.asarray(valid, dtype=bool)
    oi = np.asarray(object_index, dtype=np.int64)
    if ok.shape != (len(kp),) or oi.shape != (len(kp),):
        raise ValueError(f"count_view: valid {ok.shape} and object_index {oi.shape} must be ({len(kp)},)")
    inst = np.asarray(instance)
    if inst.max(initial=0) > len(families):
        raise ValueError(f"count_view: instance id {int(inst.max())} but {len(families)} objects in the manifest")
    h, w = inst.shape
    u = np.clip(np.rint(det[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.rint(det[:, 1]).astype(int), 0, h - 1)
    ids = inst[v, u]
    within = np.linalg.norm(det[:, None, :] - kp[None, :, :], axis=-1) <= radius  # (D, K)
    own = ok[None, :] & (oi[None, :] == ids[:, None] - 1)  # label k is a valid label of detection j's object
    near = (within & own).any(axis=1)
    found = within.any(axis=0)
    for j in np.flatnonzero(ids > 0):
        f = families[ids[j] - 1]
        counts.on[f] += 1
        counts.on_near[f] += bool(near[j])
        if j < top:
            counts.top_on[f] += 1
            counts.top_near[f] += bool(near[j])
    for k in np.flatnonzero(ok):
        counts.labels[families[oi[k]]] += 1
        counts.labels_found[families[oi[k]]] += bool(found[k])


def table(counts: FamilyCounts) -> str:
    """The markdown table of ``counts``, one row per family."""

    def share(a: int, b: int) -> str:
        return f"{100 * a / b:.1f} %" if b else "-"

    c = counts
    lines = [
        "| family | labels | labels found | on it | of them near a label | top-5 on it | of them near a label |",
        "|---|---|---|---|---|---|---|",
    ]
    for f in sorted(set(c.labels) | set(c.on)):
        lines.append(
            f"| {f} | {c.labels[f]} | {share(c.labels_found[f], c.labels[f])} | {c.on[f]} | "
            f"{share(c.on_near[f], c.on[f])} | {c.top_on[f]} | {share(c.top_near[f], c.top_on[f])} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("roots", nargs="+", help="dataset roots (graspkit generate output_dir)")
    ap.add_argument("--checkpoint", default="bundled_no_normals", help="pipeline dir, bundled or bundled_no_normals")
    ap.add_argument("--radius", type=float, default=4.0, help="px: a detection this near a label is on it")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()

    import torch

    from graspkit.bundled import resolve_checkpoint
    from graspkit.data.dataset import GraspSceneDataset
    from graspkit.pipeline.checkpoint import load_pipeline

    torch.set_num_threads(args.threads)
    pipe = load_pipeline(resolve_checkpoint(args.checkpoint)).eval()
    for root in args.roots:
        ds = GraspSceneDataset(root, representation=pipe.representation)
        counts = FamilyCounts()
        families: dict[str, list[str]] = {}  # scene dir -> its objects' families (one read per scene)
        for i in range(len(ds)):
            item = ds[i]
            scene = item["scene_dir"]
            if scene not in families:
                manifest = json.loads((Path(scene) / "manifest.json").read_text())
                families[scene] = [o["family"] for o in manifest["objects"]]
            with torch.no_grad():
                [det] = pipe.detector.detect(item["image"][None], top_k=pipe.top_k, threshold=pipe.score_threshold)
            count_view(
                counts,
                det.keypoints.numpy(),
                item["instance"].numpy(),
                families[scene],
                item["keypoints"].numpy(),
                item["valid"].numpy(),
                item["object_index"].numpy(),
                radius=args.radius,
            )
        print(f"{root}: {len(ds)} views, {args.checkpoint}, within {args.radius:g} px")
        print(table(counts))


if __name__ == "__main__":
    main()

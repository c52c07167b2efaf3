"""A head's scalar field against its targets at the ground-truth keypoints of a dataset root.

    python benchmarks/field_at_keypoints.py data/dr_train bundled_no_normals --field phi --views 24
    python benchmarks/field_at_keypoints.py data/tc_test runs/final_nn_dr/model --approach-side rightward

For every material class: the number of keypoints, the targets' and the predictions' mean and
spread (standard deviation), the mean absolute error, their correlation, and for an angle field
the share of targets and of predictions more than ``--tilt`` degrees from pi/2 (for MonoGraspNet's
``phi``: an approach tilted that far from the vertical). A regressor that learned only the median
has a spread near zero and a correlation near zero, whatever its mean error says. The fields are
read as the pipeline reads them at inference (``GraspPipeline.keypoint_fields``), at the labelled
keypoints (:class:`graspkit.data.dataset.GraspSceneDataset`, ``--approach-side`` as its option).
``--views`` spreads that many views evenly over the root.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from graspkit.bundled import resolve_checkpoint
from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
from graspkit.data.format import MATERIAL_CLASSES
from graspkit.train import load_pipeline


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root")
    ap.add_argument("checkpoint", help="a saved pipeline, or bundled / bundled_no_normals")
    ap.add_argument("--field", default="phi")
    ap.add_argument("--views", type=int, default=24)
    ap.add_argument("--approach-side", default="any", choices=["any", "rightward"])
    ap.add_argument("--tilt", type=float, default=30.0, help="degrees from pi/2 that count as tilted (angle fields)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    pipe = load_pipeline(resolve_checkpoint(args.checkpoint))
    ds = GraspSceneDataset(args.root, representation=pipe.representation, approach_side=args.approach_side)
    angle = next(f for f in pipe.representation.fields if f.name == args.field).role == "angle"
    rows = []
    for i in np.linspace(0, len(ds) - 1, min(args.views, len(ds))).round().astype(int):
        item = ds[int(i)]
        batch = collate_grasp_scenes([item])
        kp = batch["keypoints"][0][batch["keypoint_mask"][0]]
        with torch.no_grad():
            fields, _ = pipe.keypoint_fields(batch, kp, torch.zeros(len(kp), dtype=torch.long))
        rows.append(np.stack([item["fields"][args.field].numpy(), fields[args.field].numpy(),
                              item["material"].numpy()], 1))  # fmt: skip
    r = np.concatenate(rows)
    unit, scale = ("deg", 180.0 / np.pi) if angle else ("", 1.0)
    head = f"| material | keypoints | target mean ± sd ({unit}) | prediction mean ± sd | MAE | correlation |"
    print(head + (f" targets > {args.tilt:g} deg from 90 | predictions > {args.tilt:g} deg |" if angle else ""))
    print("|---" * (8 if angle else 6) + "|")
    for m, name in [(None, "all"), *enumerate(MATERIAL_CLASSES)]:
        sel = r if m is None else r[r[:, 2] == m]
        if not len(sel):
            continue
        t, p = sel[:, 0] * scale, sel[:, 1] * scale
        corr = float(np.corrcoef(t, p)[0, 1]) if t.std() > 0 and p.std() > 0 else float("nan")
        line = (f"| {name} | {len(sel)} | {t.mean():.1f} ± {t.std():.1f} | {p.mean():.1f} ± {p.std():.1f} | "
                f"{np.abs(t - p).mean():.2f} | {corr:.2f} |")  # fmt: skip
        if angle:
            line += f" {np.mean(np.abs(t - 90) > args.tilt):.3f} | {np.mean(np.abs(p - 90) > args.tilt):.3f} |"
        print(line)


if __name__ == "__main__":
    main()

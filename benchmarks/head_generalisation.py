"""How much of depth and width the DWA head predicts at ground-truth keypoints (not just their mean).

Prints, for a trained pipeline on a dataset root, the mean and standard deviation of the predicted
and true depth ``d`` (m) and width ``w`` (m) at every valid ground-truth keypoint, and the Pearson
correlation between prediction and truth. A head that only learnt the training mean has a small
predicted standard deviation and a correlation near 0; run it on the training root and on a
held-out root to see memorisation vs generalisation.

    python benchmarks/head_generalisation.py graspkit/assets/model data/test_familiar_seen --images 8
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", help="pipeline directory (graspkit train's model/, or 'bundled')")
    ap.add_argument("root", help="dataset root (graspkit generate's output_dir)")
    ap.add_argument("--images", type=int, default=8, help="images, evenly spaced over the dataset")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    from graspkit.bundled import resolve
    from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
    from graspkit.pipeline.checkpoint import load_pipeline

    pipe = load_pipeline(resolve(args.checkpoint, "model")).eval()
    ds = GraspSceneDataset(args.root, representation=pipe.representation)
    step = max(1, len(ds) // max(1, args.images))
    batch = collate_grasp_scenes([ds[i] for i in range(0, len(ds), step)][: args.images])
    mask = batch["keypoint_mask"]
    keypoints, index = batch["keypoints"][mask], torch.nonzero(mask)[:, 0]
    with torch.no_grad():
        fields, _ = pipe.keypoint_fields(batch, keypoints, index)
    print(f"{args.checkpoint} on {args.root}: {int(mask.sum())} keypoints in {mask.shape[0]} images")
    print("| field | pred mean | pred std | true mean | true std | Pearson r |")
    print("|---|---|---|---|---|---|")
    for name in ("d", "w"):
        if name not in fields:
            continue
        pred = fields[name].reshape(-1).double().numpy()
        true = batch["fields"][name][mask].reshape(-1).double().numpy()
        r = float(np.corrcoef(pred, true)[0, 1])
        print(f"| {name} | {pred.mean():.4f} | {pred.std():.4f} | {true.mean():.4f} | {true.std():.4f} | {r:.3f} |")


if __name__ == "__main__":
    main()

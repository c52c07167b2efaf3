"""A head's scalar field against its targets at the ground-truth keypoints of a dataset root.

    python benchmarks/field_at_keypoints.py data/dr_train bundled_no_normals --field phi --views 24
    python benchmarks/field_at_keypoints.py data/tc_test runs/final_nn_dr/model --approach-side rightward
    python benchmarks/field_at_keypoints.py data/up_train runs/final_nn_up --by family --fold --views 40

For every material class: the number of keypoints, the targets' and the predictions' mean and
spread (standard deviation), the mean absolute error, their correlation, and for an angle field
the share of targets and of predictions more than ``--tilt`` degrees from pi/2 (for MonoGraspNet's
``phi``: an approach tilted that far from the vertical). A regressor that learned only the median
has a spread near zero and a correlation near zero, whatever its mean error says. The fields are
read as the pipeline reads them at inference (``GraspPipeline.keypoint_fields``), at the labelled
keypoints (:class:`graspkit.data.dataset.GraspSceneDataset`, ``--approach-side`` as its option).
``--views`` spreads that many views evenly over the root. ``--by family`` groups by object family
instead of material class. ``--fold`` (angle fields) compares ``|x - 90 deg|``, the tilt from the
top-down approach, so an angle and its mirror ``180 - x`` are the same (what a head trained with
``head.options.mirror_angles`` predicts).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from graspkit.bundled import resolve_checkpoint
from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
from graspkit.data.format import MATERIAL_CLASSES, load_scene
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
    ap.add_argument("--by", default="material", choices=["material", "family"], help="rows: material class or family")
    ap.add_argument("--fold", action="store_true", help="angle fields: the tilt |x - 90 deg| (mirror-invariant)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    pipe = load_pipeline(resolve_checkpoint(args.checkpoint))
    ds = GraspSceneDataset(args.root, representation=pipe.representation, approach_side=args.approach_side)
    angle = next(f for f in pipe.representation.fields if f.name == args.field).role == "angle"
    rows, families = [], []
    for i in np.linspace(0, len(ds) - 1, min(args.views, len(ds))).round().astype(int):
        item = ds[int(i)]
        batch = collate_grasp_scenes([item])
        kp = batch["keypoints"][0][batch["keypoint_mask"][0]]
        with torch.no_grad():
            fields, _ = pipe.keypoint_fields(batch, kp, torch.zeros(len(kp), dtype=torch.long))
        if args.by == "family":
            objects = load_scene(ds.locate(int(i))[0]).objects
            names = sorted({o.model.family for o in objects} | set(families))
            families = names
            group = np.array([names.index(objects[j].model.family) for j in item["object_index"].numpy()])
        else:
            group = item["material"].numpy()
        rows.append((item["fields"][args.field].numpy(), fields[args.field].numpy(), group,
                     list(families) if args.by == "family" else None))  # fmt: skip
    groups = list(MATERIAL_CLASSES) if args.by == "material" else families
    r = np.concatenate([np.stack([t, p, [groups.index(names[g]) for g in grp] if names else grp], 1)
                        for t, p, grp, names in rows])  # fmt: skip
    unit, scale = ("deg", 180.0 / np.pi) if angle else ("", 1.0)
    if angle and args.fold:
        r[:, :2] = np.abs(r[:, :2] - np.pi / 2) + np.pi / 2  # the tilt, shown as 90 + tilt
    head = f"| {args.by} | keypoints | target mean ± sd ({unit}) | prediction mean ± sd | MAE | correlation |"
    print(head + (f" targets > {args.tilt:g} deg from 90 | predictions > {args.tilt:g} deg |" if angle else ""))
    print("|---" * (8 if angle else 6) + "|")
    for m, name in [(None, "all"), *enumerate(groups)]:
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

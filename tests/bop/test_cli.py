"""From the CLI: the BOP fixture imports, trains one quick epoch and is evaluated analytically."""

from __future__ import annotations

import json

import numpy as np
import pytest

from graspkit.bop import read_bop_split
from graspkit.cli import main
from graspkit.data.format import list_scenes, load_scene

pytestmark = pytest.mark.slow

#: registered components only, tiny (timm's test network, 32 px crops), one epoch per stage
TINY_TRAIN = (
    "backbone=convnext_atto", "head.options.hidden_dim=16", "crop.size=32", "crop.radius=8",
    "detector.options.backbone=test_resnet", "detector.options.neck_channels=16", "detector.options.head_channels=16",
    "normal_source.options.backbone=test_resnet", "train.detector.epochs=1", "train.normals.epochs=1",
    "train.dwa.epochs=1", "train.dwa.batch_size=16", "train.dwa.images_per_batch=2", "threads=1", "progress=false",
)  # fmt: skip


def _precision_checks(results: dict, top_k: int) -> np.ndarray:
    P = np.asarray(results["precision"])
    assert P.shape == (top_k, len(results["mus"])) and results["n_views"] == 3
    assert np.all((P >= 0) & (P <= 1))
    # force closure at a friction coefficient holds at every larger one: P grows with mu
    order = np.argsort(results["mus"])
    assert np.all(np.diff(P[:, order], axis=1) >= -1e-12)
    assert results["ap"] == pytest.approx(P.mean())
    return P


def test_import_train_and_evaluate_from_the_cli(bop_root, tmp_path, capsys):
    scenes, model = tmp_path / "scenes", tmp_path / "model"
    rc = main(["import-bop", str(bop_root), "--split", "test", f"output_dir={scenes}", "grasps.n_samples=40",
               "progress=false", f"hydra.run.dir={tmp_path / 'run_import'}"])  # fmt: skip
    assert rc == 0
    summary = json.loads((tmp_path / "run_import" / "import_bop.json").read_text())
    assert summary["written"] == ["000001/000000", "000001/000001", "000001/000002"]
    assert [load_scene(p).manifest.source.im_id for p in list_scenes(scenes)] == [0, 1, 2]

    rc = main(["train", f"data.train={scenes}", f"data.test={scenes}", *TINY_TRAIN, f"output_dir={model}",
               f"hydra.run.dir={tmp_path / 'run_train'}"])  # fmt: skip
    assert rc == 0 and (model / "model" / "weights.safetensors").is_file()
    metrics = json.loads((model / "metrics.json").read_text())
    assert metrics["metrics"]["overall"]["n_gt"] > 0  # the held-out evaluation read the imported scenes

    top_k = 10
    rc = main(["evaluate-scenes", f"data={scenes}", "method=monograsp", f"models.monograsp={model}", f"top_k={top_k}",
               "progress=false", f"hydra.run.dir={tmp_path / 'run_eval'}"])  # fmt: skip
    assert rc == 0
    learned = json.loads((tmp_path / "run_eval" / "scene_results.json").read_text())
    _precision_checks(learned, top_k)
    assert learned["method"]["name"] == "monograsp"
    assert "P@k mu=0.8" in capsys.readouterr().out

    # the oracle's antipodal, collision-free labels on the true meshes are force closure: an upper bound
    rc = main(["evaluate-scenes", f"data={scenes}", "method=oracle", "method.options.n_samples=40", f"top_k={top_k}",
               "progress=false", f"hydra.run.dir={tmp_path / 'run_oracle'}"])  # fmt: skip
    assert rc == 0
    oracle = _precision_checks(json.loads((tmp_path / "run_oracle" / "scene_results.json").read_text()), top_k)
    assert oracle[:, -1].mean() >= 0.9 and oracle.mean() >= 0.9


def test_export_from_the_cli(tmp_path, bop_root):
    scenes = tmp_path / "scenes"
    assert main(["import-bop", str(bop_root), "--split=test", f"output_dir={scenes}", "grasps.n_samples=10",
                 "plane.method=dataset_world", "progress=false", f"hydra.run.dir={tmp_path / 'r1'}"]) == 0  # fmt: skip
    assert main(["export-bop", str(scenes), f"output_dir={tmp_path / 'bop'}", "split=val", "progress=false",
                 f"hydra.run.dir={tmp_path / 'r2'}"]) == 0  # fmt: skip
    exported = sorted(p.name for p in (tmp_path / "bop" / "val").iterdir())
    assert exported == [f"{1_000_000 + i:06d}" for i in range(3)]
    images, missing = read_bop_split(tmp_path / "bop", "val")  # and the export reads back as BOP
    assert [(im.scene_id, im.im_id, len(im.gt)) for im in images] == [(1_000_000 + i, 0, 2) for i in range(3)]
    assert missing == {}
    assert json.loads((tmp_path / "r2" / "export_bop.json").read_text())["written"] == [
        p.name for p in list_scenes(scenes)]  # fmt: skip

"""The train app as a Hydra job (``python -m graspkit.train``): a single run, validation errors, the
multirun metrics table (callback unit test; joblib sweep, slow) and torchrun with 2 CPU ranks (slow)."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from graspkit.train.callbacks import collect_job_metrics, write_metrics_table

#: registered components only: a subprocess does not see the tests' in-process tiny backbone
SUBPROCESS_MODELS = (
    "backbone=convnext_atto",
    "head.options.hidden_dim=16",
    "crop.size=32",
    "crop.radius=8",
    "train.detector.epochs=1",
    "train.normals.epochs=1",
    "train.dwa.epochs=1",
    "train.dwa.batch_size=16",
    "train.dwa.images_per_batch=2",
    "train.val_every_n_epochs=0",
    "threads=1",
    "progress=false",
)


def _data(root) -> list[str]:
    return [f"data.train={root}", f"data.test={root}"]


def _image_nets(normal_source: str = "learned") -> list[str]:
    nets = ["detector.options.backbone=test_resnet", "detector.options.neck_channels=16",
            "detector.options.head_channels=16"]  # fmt: skip
    return nets + (["normal_source.options.backbone=test_resnet"] if normal_source == "learned" else [])


def _run(args, cwd, timeout=600, module=("-m", "graspkit.train")):
    env = {**os.environ, "HYDRA_FULL_ERROR": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, *module, *args], cwd=cwd, capture_output=True, text=True, env=env,
                          timeout=timeout)  # fmt: skip


def test_single_run_writes_into_the_hydra_job_dir(tmp_path, tiny_root):
    out = _run(["hydra.run.dir=run", *_data(tiny_root), *_image_nets(), *SUBPROCESS_MODELS], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    run = tmp_path / "run"
    doc = json.loads((run / "metrics.json").read_text())
    assert "backbone=convnext_atto" in doc["overrides"]
    assert (run / ".hydra" / "config.yaml").is_file() and (run / "model" / "weights.safetensors").is_file()
    assert "| overall |" in out.stdout and "Held-out metrics" in out.stdout
    assert not (tmp_path / "metrics_table.md").exists()  # single runs write no sweep table


def test_invalid_config_fails_with_the_key(tmp_path):
    out = _run(["hydra.run.dir=run", "train.stages=[detector,bogus]"], tmp_path)
    assert out.returncode != 0
    assert "train.stages" in out.stderr and "bogus" in out.stderr


def _fake_job(root: Path, num: int, overrides: list[str], metrics: dict | None) -> None:
    d = root / str(num)
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    if metrics is not None:
        (d / "metrics.json").write_text(json.dumps(metrics))


def _metrics(recall: float) -> dict:
    from graspkit.eval.metrics import CLASS_NAMES, METRIC_NAMES

    rows = {c: {"n_gt": 10, "n_det": 8, **{m: None for m in METRIC_NAMES}} for c in CLASS_NAMES}
    rows["overall"]["kp_recall"] = recall
    rows["transparent"]["depth_rmse_m"] = 0.5
    return {"radius_px": 4.0, "n_images": 2, "classes": list(CLASS_NAMES), "metrics": rows}


def test_metrics_table_of_a_sweep(tmp_path):
    _fake_job(tmp_path, 0, ["normal_source=learned", "backbone=resnet18", "threads=1"], _metrics(0.25))
    _fake_job(tmp_path, 10, ["normal_source=none", "backbone=resnet18", "threads=1"], _metrics(0.5))
    _fake_job(tmp_path, 2, ["normal_source=none", "+seed=3", "threads=1"], None)  # a job that died
    records = collect_job_metrics(tmp_path)
    assert [r["job"] for r in records] == ["0", "2", "10"]  # by job number
    assert records[1]["status"] == "no metrics.json" and records[1]["overrides"] == {
        "normal_source": "none",
        "seed": "3",
        "threads": "1",
    }
    md, csv_path = write_metrics_table(tmp_path)
    text = md.read_text()
    assert "## overall" in text and "## transparent" in text
    assert "Overrides shared by every job: `threads=1`" in text  # not a column of the Markdown
    header = next(line for line in text.splitlines() if line.startswith("| job |"))
    assert header.startswith("| job | normal_source | backbone | seed | GT kps | dets | P@4px | R@4px |")
    overall = text.split("## overall")[1].split("##")[0]
    assert "| 0 | learned | resnet18 |  | 10 | 8 | - | 0.250 |" in overall
    assert "| 2 | none |  | 3 | no metrics.json |" in overall
    rows = list(csv.DictReader(csv_path.open()))
    assert [r["job"] for r in rows] == ["0", "2", "10"]
    assert rows[2]["overall/kp_recall"] == "0.5" and rows[0]["transparent/depth_rmse_m"] == "0.5"
    assert rows[1]["status"] == "no metrics.json" and rows[1]["overall/kp_recall"] == ""
    assert all(r["threads"] == "1" for r in rows)  # the CSV keeps every override


@pytest.mark.slow
def test_joblib_multirun_gives_one_comparable_table(tmp_path, tiny_root):
    args = [
        "-m",
        "normal_source=learned,none",
        "backbone=convnext_atto,resnet18",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        "hydra.sweep.dir=sweep",
        *_data(tiny_root),
        "detector.options.backbone=test_resnet",
        "detector.options.neck_channels=16",
        "detector.options.head_channels=16",
        *[a for a in SUBPROCESS_MODELS if not a.startswith("backbone=")],
    ]
    out = _run(args, tmp_path, timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    sweep = tmp_path / "sweep"
    assert len(list(sweep.glob("*/metrics.json"))) == 4
    text = (sweep / "metrics_table.md").read_text()
    overall = text.split("## overall")[1].split("##")[0]
    rows = [line for line in overall.splitlines() if line.startswith("| ") and not line.startswith("| job")]
    assert len(rows) == 4
    combos = {tuple(c.strip() for c in r.split("|")[2:4]) for r in rows}
    assert combos == {(n, b) for n in ("learned", "none") for b in ("convnext_atto", "resnet18")}
    table = list(csv.DictReader((sweep / "metrics_table.csv").open()))
    assert len(table) == 4 and all(r["overall/depth_rmse_m"] for r in table)
    none_rows = [r for r in table if r["normal_source"] == "none"]
    assert all(r["overall/normal_err_deg"] == "" and r["overall/n_x_err_deg"] for r in none_rows)


@pytest.mark.slow
def test_torchrun_two_cpu_ranks(tmp_path, tiny_root):
    if shutil.which("torchrun") is None and not (Path(sys.executable).parent / "torchrun").exists():
        pytest.skip("torchrun not installed")
    args = ["--standalone", "--nproc_per_node=2", "-m", "graspkit.train", "hydra.run.dir=run",
            *_data(tiny_root), *_image_nets(), *SUBPROCESS_MODELS, "device=cpu"]  # fmt: skip
    out = _run(args, tmp_path, timeout=900, module=("-m", "torch.distributed.run"))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    run = tmp_path / "run"
    doc = json.loads((run / "metrics.json").read_text())
    n_images = doc["n_images"]
    stages = doc["training"]["stages"]
    # each rank trains on half the images per epoch (DistributedSampler-style shards, batch 2 per rank)
    assert stages["detector"]["steps"] == -(-(n_images // 2) // 2)
    assert out.stdout.count("Held-out metrics") == 1  # only rank 0 evaluates and prints
    from graspkit.train.checkpoint import load_pipeline

    load_pipeline(run)

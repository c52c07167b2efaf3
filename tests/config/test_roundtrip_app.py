"""The main job (``graspkit roundtrip``) in-process, through the CLI and under Hydra multirun
with the basic, joblib and submitit_local launchers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from graspkit.apps.roundtrip import format_tables, load_sample, run_roundtrip
from graspkit.config import RoundtripConfig, validate_config
from graspkit.config import compose_config as compose_app

TOL = {"float64": (1e-9, 1e-6, 1e-12), "float32": (2e-5, 5e-2, 1e-6)}


def _check(result, dtype):
    t_tol, r_tol, w_tol = TOL[dtype]
    assert result["roundtrip"], "no codec ran"
    for row in result["roundtrip"] + result["conversions"]:
        assert row["max_translation_m"] < t_tol, row
        assert row["max_rotation_deg"] < r_tol, row
        assert row["max_width_m"] < w_tol, row


@pytest.mark.parametrize("backend", ["numpy", "torch"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_roundtrip_in_process(backend, dtype):
    conf = validate_config(RoundtripConfig, compose_app("roundtrip", [f"backend={backend}", f"dtype={dtype}"]))
    result = run_roundtrip(conf)
    names = {r["representation"] for r in result["roundtrip"]}
    assert {"contact_graspnet", "l2g", "monograsp"} <= names
    n = len(names)
    assert len(result["conversions"]) == n * (n - 1)
    _check(result, dtype)
    table = format_tables(result)
    assert "| monograsp |" in table and "Conversion" in table


def test_bundled_sample_is_a_valid_tabletop_set():
    grasps, ctx = load_sample()
    assert len(grasps) >= 100 and grasps.frame == "base"
    assert (grasps.approach @ ctx.platform_normal < 0).all()


def _run_cli(args, cwd):
    env = {**os.environ, "HYDRA_FULL_ERROR": "1"}
    return subprocess.run(
        [sys.executable, "-m", "graspkit.cli", *args], cwd=cwd, capture_output=True, text=True, env=env, timeout=600
    )


def test_cli_main_job_prints_table_and_writes_json(tmp_path):
    out = _run_cli(["roundtrip", "hydra.run.dir=run"], tmp_path)
    assert out.returncode == 0, out.stderr
    assert "| contact_graspnet |" in out.stdout and "| l2g |" in out.stdout
    result = json.loads((tmp_path / "run" / "roundtrip.json").read_text())
    _check(result, "float64")


def test_cli_reports_validation_errors(tmp_path):
    out = _run_cli(["roundtrip", "hydra.run.dir=run", "representations=[nope]"], tmp_path)
    assert out.returncode != 0
    assert "nope" in out.stderr and "valid choices" in out.stderr


def _sweep(tmp_path, launcher_overrides):
    args = [
        "roundtrip",
        "-m",
        "representations=selected",
        "representation=contact_graspnet,monograsp",
        "backend=numpy,torch",
        "hydra.sweep.dir=sweep",
        *launcher_overrides,
    ]
    out = _run_cli(args, tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    results = sorted((tmp_path / "sweep").glob("*/roundtrip.json"))
    assert len(results) == 4, list((tmp_path / "sweep").rglob("*"))
    combos = set()
    for p in results:
        r = json.loads(p.read_text())
        _check(r, "float64")
        combos.add((r["roundtrip"][0]["representation"], r["backend"]))
    assert combos == {(a, b) for a in ("contact_graspnet", "monograsp") for b in ("numpy", "torch")}


def test_multirun_basic_launcher(tmp_path):
    _sweep(tmp_path, [])


@pytest.mark.slow
def test_multirun_joblib_launcher(tmp_path):
    _sweep(tmp_path, ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"])


@pytest.mark.slow
def test_multirun_submitit_local_launcher(tmp_path):
    _sweep(tmp_path, ["hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10"])
    assert list(Path(tmp_path / "sweep").rglob("*submitit*")) or list(Path(tmp_path / "sweep").rglob("*.pkl"))

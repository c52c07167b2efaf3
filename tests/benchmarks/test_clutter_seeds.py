"""benchmarks/clutter_seeds.py: pooled rounds and the executed attempts' breakdown, hand-worked."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "clutter_seeds", Path(__file__).resolve().parents[2] / "benchmarks" / "clutter_seeds.py"
)
cs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cs)

OBJECTS = [
    {"name": "mug_0000", "family": "mug", "material": "normal"},
    {"name": "wine_glass_0001", "family": "wine_glass", "material": "transparent"},
]


def _trial(target: str, success: bool, outcome: str) -> dict:
    return {"target_name": target, "success": success, "outcome": outcome}


def _job(tmp_path: Path, seed: int) -> str:
    """One job, two rounds: round 0 removes the mug, misses the glass twice (ends); round 1 finds
    no grasp on its first attempt."""
    rounds = [
        {"size": 2, "scene": 0, "round": 0, "removed": 1, "initial": 2, "objects": OBJECTS,
         "attempts": [{"trial": _trial("mug_0000", True, "success")},
                      {"trial": _trial("wine_glass_0001", False, "no contact")},
                      {"trial": _trial("wine_glass_0001", False, "collision on approach")}]},
        {"size": 2, "scene": 0, "round": 1, "removed": 0, "initial": 2, "objects": OBJECTS,
         "attempts": [{"trial": None, "result": "no grasp found"}]},
    ]  # fmt: skip
    d = tmp_path / f"s{seed}"
    d.mkdir()
    (d / "results.json").write_text(json.dumps({"config": {"seed": seed}, "clutter": rounds}))
    return str(d)


def test_rounds_pool_and_refuse_a_repeated_seed(tmp_path):
    a = _job(tmp_path, 0)
    rounds = cs.rounds_of([a])
    assert rounds == {(0, 2, 0, 0): (1, 2), (0, 2, 0, 1): (0, 2)}
    with pytest.raises(SystemExit, match="appears twice"):
        cs.rounds_of([a, a])


def test_dir_lists_expand_globs_to_job_directories_in_order(tmp_path):
    jobs = [_job(tmp_path, s) for s in (17, 0, 42)]
    (tmp_path / "s9").mkdir()  # matches the glob but is no job: skipped
    assert cs.expand_dirs(str(tmp_path / "s*")) == sorted(jobs)
    assert cs.expand_dirs(f"{jobs[0]},{tmp_path / 's4?'}") == [jobs[0], jobs[2]]
    rounds = cs.rounds_of(cs.expand_dirs(str(tmp_path / "s*")))
    assert sorted({k[0] for k in rounds}) == [0, 17, 42]
    with pytest.raises(SystemExit, match="matches no directory"):
        cs.expand_dirs(str(tmp_path / "t*"))
    with pytest.raises(SystemExit, match="empty entry"):
        cs.expand_dirs(f"{jobs[0]},")


def test_attempt_records_contexts_targets_and_outcomes(tmp_path):
    """The first attempt is ``first``; the one after the removal ``after removal``; the one after
    the miss ``after failure``; the attempt without a grasp is counted apart."""
    records, without = cs.attempt_records([_job(tmp_path, 0)])
    assert without == 1
    assert [r["context"] for r in records] == ["first", "after removal", "after failure"]
    assert [(r["family"], r["material"], r["success"]) for r in records] == [
        ("mug", "normal", True), ("wine_glass", "transparent", False), ("wine_glass", "transparent", False)
    ]  # fmt: skip
    table = cs.attempt_table("m", records, without)
    assert "m: 3 executed attempts, 1 without a grasp" in table
    assert "| context | first | 1 / 1 | 100.0 % |" in table
    assert "| context | after failure | 0 / 1 | 0.0 % |" in table
    assert "| family | wine_glass | 0 / 2 | 0.0 % |" in table
    assert "| material | normal | 1 / 1 | 100.0 % |" in table
    assert "| failure | no contact | 1 of 3 | 33.3 % |" in table
    assert "| failure | collision on approach | 1 of 3 | 33.3 % |" in table


def test_attempt_records_refuse_a_target_outside_the_round(tmp_path):
    d = Path(_job(tmp_path, 0))
    doc = json.loads((d / "results.json").read_text())
    doc["clutter"][0]["attempts"][0]["trial"]["target_name"] = "kettle_0000"
    (d / "results.json").write_text(json.dumps(doc))
    with pytest.raises(SystemExit, match="kettle_0000"):
        cs.attempt_records([str(d)])

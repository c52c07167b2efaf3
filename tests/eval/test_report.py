"""Results tables of graspkit.eval.report from synthetic protocol records with hand-checkable
numbers, and the multirun callback merging job directories into one comparison."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf
from PIL import Image

from graspkit.eval.protocols import summarize
from graspkit.eval.report import (
    ComparisonCallback,
    format_ladder_markdown,
    format_results_markdown,
    result_cells,
    wilson_interval,
    write_report,
)


def _trials(successes: int, n: int = 15, force_closure: bool | None = None) -> list[dict]:
    check = None if force_closure is None else {"force_closure": force_closure}
    return [{"success": k < successes, "analytic": check} for k in range(n)]


def _single(obj: str, family: str, material: str, split: str, seen: int, unseen: int, fc: bool | None = None):
    return [{"object": obj, "family": family, "material": material, "object_split": split, "style_split": style,
             "successes": s, "trials": _trials(s, force_closure=fc if style == "seen" else None)}
            for style, s in (("seen", seen), ("unseen", unseen))]  # fmt: skip


def _round(size: int, removed: int, attempts: int) -> dict:
    end = "cleared" if removed == size else "2 consecutive failures"
    return {"size": size, "initial": size, "removed": removed, "completion": removed / size,
            "successes": removed, "n_attempts": attempts, "attempts": [], "end": end}  # fmt: skip


def _results(method: str = "monograsp", scale: int = 1) -> dict:
    """Objects (successes of 15, seen / unseen): mug 12 / 9, can 15 / 6, jar 3 / 0 (mug's seen trials
    analytically force closure); clutter: size 4 removed 4 and 2 of 4 in 4 attempts each, size 5
    removed 3 of 5 in 5 attempts. ``scale=0`` zeroes every success."""
    single = (_single("mug_0000", "mug", "normal", "familiar", 12 * scale, 9 * scale, fc=True)
              + _single("can_0000", "can", "reflective", "familiar", 15 * scale, 6 * scale)
              + _single("jar_0000", "jar", "transparent", "unfamiliar", 3 * scale, 0))  # fmt: skip
    clutter = [_round(4, 4 * scale, 4), _round(4, 2 * scale, 4), _round(5, 3 * scale, 5)]
    return {"method": {"name": method, "consumes": ["rgb"]}, "metrics": summarize(single, clutter),
            "config": {"seed": 0, "single": {"positions": 3, "grasps_per_position": 5},
                       "clutter": {"scenes_per_size": 2, "trials": 2}, "camera": {"width": 320, "height": 240},
                       "render": {"spp": 16}}}  # fmt: skip


def test_summary_groups_by_hand():
    g = _results()["metrics"]["single"]["groups"]
    assert g["familiar/seen"] == {"successes": 27, "trials": 30, "rate": 0.9}
    assert g["unfamiliar/unseen"] == {"successes": 0, "trials": 15, "rate": 0.0}
    assert g["overall"] == {"successes": 45, "trials": 90, "rate": 0.5}
    assert g["challenging"] == {"successes": 24, "trials": 60, "rate": 0.4}  # can + jar
    assert "material/reflective/unseen" in g and "material/normal/seen" in g
    # by object split: the mug (normal) and the can (reflective) are familiar, the jar (transparent) not
    assert g["material/normal/familiar"] == {"successes": 21, "trials": 30, "rate": 0.7}
    assert g["material/transparent/unfamiliar"] == {"successes": 3, "trials": 30, "rate": 0.1}
    assert g["challenging/familiar"] == {"successes": 21, "trials": 30, "rate": 0.7}  # the can
    assert "material/normal/unfamiliar" not in g and "material/transparent/familiar" not in g
    c = _results()["metrics"]["clutter"]["groups"]
    assert c["4"]["completion_rate"] == 0.75 and c["5"]["completion_rate"] == 0.6
    assert c["overall"]["completion_rate"] == pytest.approx(0.7)  # mean over rounds (1, 0.5, 0.6)
    assert c["overall"]["grasp_success_rate"] == pytest.approx(9 / 13)
    assert c["overall"]["ends"] == {"2 consecutive failures": 2, "cleared": 1}
    a = _results()["metrics"]["analytic_vs_physics"]
    assert (a["both"], a["analytic_only"], a["physics_only"], a["neither"], a["checked"]) == (12, 3, 0, 0, 15)


def test_markdown_table_in_the_papers_layout():
    md = format_results_markdown(_results())
    lines = set(md.splitlines())
    assert "| object | family | material | split | S | Un-S | avg |" in lines
    for row in ("| mug_0000 | mug | normal | familiar | 80.0 | 60.0 | 70.0 |",
                "| can_0000 | can | reflective | familiar | 100.0 | 40.0 | 70.0 |",
                "| jar_0000 | jar | transparent | unfamiliar | 20.0 | 0.0 | 10.0 |",
                "| **familiar** | | | | 90.0 | 50.0 | 70.0 |",
                "| **unfamiliar** | | | | 20.0 | 0.0 | 10.0 |",
                "| **average** | | | | 66.7 | 33.3 | 50.0 |",
                "| normal | 80.0 | 60.0 | 70.0 | 30 |",
                "| transparent | 20.0 | 0.0 | 10.0 | 30 |",
                "| transparent + reflective | 60.0 | 20.0 | 40.0 | 60 |",
                "| 4 | 75.0 | 6 / 8 | 75.0 | 6 / 8 |",
                "| 5 | 60.0 | 3 / 5 | 60.0 | 3 / 5 |",
                "| all | 70.0 | 9 / 13 | 69.2 | 9 / 13 |",
                "| material | familiar | unfamiliar | familiar trials | unfamiliar trials |",
                "| normal | 70.0 | - | 30 | 0 |",
                "| transparent | - | 10.0 | 0 | 30 |",
                "| transparent + reflective | 70.0 | 10.0 | 30 | 30 |",
                "| force closure | 12 | 3 |",
                "Agreement 80.0 % of 15 grasps."):  # fmt: skip
        assert row in lines, row
    assert "(3 positions x 5 grasps per object and scene split)" in md


def test_an_empty_group_is_a_dash_not_zero():
    res = _results()
    res["metrics"] = summarize(_single("mug_0000", "mug", "normal", "familiar", 3, 3)[:1], [])
    md = format_results_markdown(res)
    assert "| mug_0000 | mug | normal | familiar | 20.0 | - | 20.0 |" in md
    assert "| reflective | - | - | - | 0 |" in md and "Clutter removal" not in md


def test_report_files_csv_and_png(tmp_path):
    paths = write_report(_results(), tmp_path)
    assert set(paths) == {"md", "csv", "png"}
    rows = list(csv.DictReader(paths["csv"].open()))
    by_key = {(r["section"], r["row"], r["column"]): r for r in rows}
    assert by_key[("group", "familiar", "S")] == {"section": "group", "row": "familiar", "column": "S",
                                                  "rate": "0.9", "successes": "27", "trials": "30"}  # fmt: skip
    assert by_key[("clutter", "5", "completion")]["rate"] == "0.6"
    assert by_key[("object", "jar_0000", "avg")]["successes"] == "3"
    assert len(rows) == len(result_cells(_results()["metrics"]))
    with Image.open(paths["png"]) as im:
        assert im.format == "PNG" and im.size[0] >= 360 and im.size[1] > 300


def _job(root: Path, num: int, overrides: list[str], results: dict | None) -> Path:
    d = root / str(num)
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    if results is not None:
        (d / "results.json").write_text(json.dumps(results))
    return d


def test_multirun_callback_merges_the_jobs_into_one_comparison(tmp_path, capsys):
    _job(tmp_path, 0, ["method=monograsp"], _results("monograsp"))
    _job(tmp_path, 1, ["method=depth_sensor"], _results("depth_sensor", scale=0))
    _job(tmp_path, 2, ["method=depth_mono"], None)  # a failed job keeps its column
    ComparisonCallback().on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)}}}))
    md = (tmp_path / "comparison.md").read_text()
    lines = set(md.splitlines())
    assert "| | monograsp | depth_sensor | depth_mono |" in lines
    # rates with 95 % Wilson intervals: 27 / 30 -> (74.4-96.5), 0 / 30 -> (0.0-11.4), 45 / 90 -> (39.9-60.1)
    assert "| familiar, S | 90.0 (74.4-96.5) | 0.0 (0.0-11.4) | - |" in lines
    assert "| **average** | 50.0 (39.9-60.1) | 0.0 (0.0-4.1) | - |" in lines
    assert "| transparent + reflective | 40.0 (28.6-52.6) | 0.0 (0.0-6.0) | - |" in lines
    assert "| normal, familiar | 70.0 (52.1-83.3) | 0.0 (0.0-11.4) | - |" in lines  # the mug, 21 / 30
    assert "| normal, unfamiliar | - | - | - |" in lines
    assert "| 4 objects | 75.0 (40.9-92.9) | 0.0 (0.0-32.4) | - |" in lines
    assert "| mug_0000 | 80.0 | 60.0 | 0.0 | 0.0 | - | - |" in lines
    assert "| depth_mono | 2 | no results.json | method=depth_mono |" in md
    assert "78.9" in md  # the paper's headline, labelled as the paper's
    doc = json.loads((tmp_path / "comparison.json").read_text())
    assert [j["column"] for j in doc["jobs"]] == ["monograsp", "depth_sensor", "depth_mono"]
    assert doc["jobs"][0]["config"]["single"]["positions"] == 3 and doc["jobs"][2]["config"] is None
    rows = list(csv.DictReader((tmp_path / "comparison.csv").open()))
    assert {r["label"] for r in rows} == {"monograsp", "depth_sensor", "depth_mono"}
    assert {r["method"] for r in rows} == {"monograsp", "depth_sensor", "depth_mono"}  # the override column
    assert (tmp_path / "comparison.png").stat().st_size > 0
    assert "wrote" in capsys.readouterr().out


def test_two_jobs_of_one_method_get_distinct_columns(tmp_path):
    _job(tmp_path, 0, ["method=oracle", "seed=0"], _results("oracle"))
    _job(tmp_path, 1, ["method=oracle", "seed=1"], _results("oracle"))
    ComparisonCallback(name="cmp").on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path)}}}))
    assert "| | oracle (job 0) | oracle (job 1) |" in (tmp_path / "cmp.md").read_text()


_RECORD = st.tuples(
    st.sampled_from(["a", "b", "c", "d"]),
    st.sampled_from(["familiar", "unfamiliar"]),
    st.sampled_from(["normal", "reflective", "transparent"]),
    st.sampled_from(["seen", "unseen"]),
    st.integers(0, 5),
)


@settings(max_examples=40, deadline=None)
@given(st.lists(_RECORD, min_size=1, max_size=12))
def test_group_rates_equal_a_direct_count(rows):
    """Every group rate of ``summarize`` is successes / trials over the records in it (5 trials per
    record, missing ones included), and every object row sums its records."""
    names = {}
    records = []
    for obj, split, material, style, s in rows:
        split, material = names.setdefault(obj, (split, material))  # one split and material per object
        records.append({"object": obj, "family": obj, "material": material, "object_split": split,
                        "style_split": style, "successes": s, "trials": _trials(s, n=5)})  # fmt: skip
    groups = summarize(records, [])["single"]["groups"]

    def count(pred):
        sel = [r for r in records if pred(r)]
        return sum(r["successes"] for r in sel), 5 * len(sel)

    for split in ("familiar", "unfamiliar"):
        for style in ("seen", "unseen"):
            s, n = count(lambda r, a=split, b=style: r["object_split"] == a and r["style_split"] == b)
            got = groups.get(f"{split}/{style}")
            assert (got is None and n == 0) or (got["successes"], got["trials"]) == (s, n)
    s, n = count(lambda r: r["material"] in ("reflective", "transparent"))
    got = groups.get("challenging")
    assert (got is None and n == 0) or got["rate"] == pytest.approx(s / n)
    for material in ("normal", "reflective", "transparent"):
        for split in ("familiar", "unfamiliar"):
            s, n = count(lambda r, a=material, b=split: r["material"] == a and r["object_split"] == b)
            got = groups.get(f"material/{material}/{split}")
            assert (got is None and n == 0) or (got["successes"], got["trials"]) == (s, n)
    assert groups["overall"]["rate"] == pytest.approx(sum(r["successes"] for r in records) / (5 * len(records)))


# ------------------------------------------------------------------------------------ intervals, ladder
def _wilson_reference(s: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The interval from its definition: the roots in p of (s/n - p)^2 = z^2 p (1 - p) / n, found by
    bisection on each side of s/n (the score test's acceptance region)."""

    def f(p):
        return (s / n - p) ** 2 - z * z * p * (1 - p) / n

    def bisect(lo, hi):
        for _ in range(200):
            mid = (lo + hi) / 2
            if (f(lo) > 0) == (f(mid) > 0):
                lo = mid
            else:
                hi = mid
        return (lo + hi) / 2

    p = s / n
    low = 0.0 if s == 0 else bisect(0.0, p)
    high = 1.0 if s == n else bisect(p, 1.0)
    return low, high


def test_wilson_interval_by_hand_and_edges():
    lo, hi = wilson_interval(27, 30)  # p = 0.9: centre 0.9640/1.1280, half 1.96*0.06377/1.1280
    assert lo == pytest.approx(0.74379, abs=1e-5) and hi == pytest.approx(0.96541, abs=1e-5)
    lo, hi = wilson_interval(0, 30)
    assert lo == 0.0 and hi == pytest.approx(3.8415 / 33.8415, abs=1e-4)  # z^2 / (n + z^2)
    assert wilson_interval(30, 30)[1] == 1.0
    for bad in ((1, 0), (-1, 3), (4, 3)):
        with pytest.raises(ValueError, match="wilson_interval"):
            wilson_interval(*bad)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 500).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_interval_matches_its_definition(sn):
    s, n = sn
    lo, hi = wilson_interval(s, n)
    rlo, rhi = _wilson_reference(s, n)
    assert lo == pytest.approx(rlo, abs=1e-9) and hi == pytest.approx(rhi, abs=1e-9)
    assert 0.0 <= lo <= s / n <= hi <= 1.0


def _ladder_results(rung: str, scale: int) -> dict:
    res = _results(f"monograsp[{ {'ground_truth': 'gt=all', 'learned': 'learned=all'}.get(rung, 'learned=' + rung)}]",
                   scale=scale)  # fmt: skip
    stages = ["detector", "normals", "d"]
    res["method"].update(checkpoint="ckpt", ladder={"rung": rung, "stages": stages,
                                                    "ground_truth": [s for s in stages if s != rung]})  # fmt: skip
    return res


def test_the_ladder_table_orders_rungs_and_charges_each_stage(tmp_path):
    for job, (rung, scale) in enumerate((("learned", 0), ("d", 0), ("ground_truth", 1), ("detector", 1))):
        _job(tmp_path, job, [f"method.options.ladder={rung}"], _ladder_results(rung, scale))
    _job(tmp_path, 4, ["method=oracle"], _results("oracle"))  # not a ladder job: not in the ladder
    from graspkit.train.callbacks import collect_job_metrics

    md = format_ladder_markdown(collect_job_metrics(tmp_path, "results.json"))
    lines = md.splitlines()
    rows = [ln for ln in lines if ln.startswith("| monograsp")]
    assert [r.split(" | ")[0] for r in rows] == ["| monograsp[gt=all]", "| monograsp[learned=detector]",
                                                 "| monograsp[learned=d]", "| monograsp[learned=all]"]  # fmt: skip
    # all GT 45 / 90 = 50 %; the learned depth loses everything: cost 50 points
    assert rows[0].startswith("| monograsp[gt=all] | none | 50.0 (39.9-60.1) |") and rows[0].endswith("| 0.0 |")
    assert rows[2].startswith("| monograsp[learned=d] | d | 0.0 (0.0-4.1) |") and rows[2].endswith("| 50.0 |")
    assert "| rung | learned | all single | normal | transparent | reflective | clutter | cost (points) |" in lines
    assert format_ladder_markdown(collect_job_metrics(tmp_path / "4", "results.json")) == ""


def _single_doc(successes, trials=5, objects=None):
    objects = objects or [f"obj{i}" for i in range(len(successes))]
    return {"single": [
        {"object": o, "object_split": "familiar", "style_split": "seen", "position": 0, "successes": s,
         "trials": [{"success": k < s} for k in range(trials)]}
        for o, s in zip(objects, successes)
    ]}  # fmt: skip


def test_paired_positions_hand_worked():
    from graspkit.eval.report import paired_positions

    a, b = _single_doc([0, 1, 2, 5]), _single_doc([1, 1, 4, 3])
    r = paired_positions(a, b, n_bootstrap=2000)
    # d = (0.2, 0, 0.4, -0.4): mean 0.05; 2 better, 1 worse, 1 equal; pooled 8/20 and 9/20
    assert r["n"] == 4 and r["mean_difference"] == pytest.approx(0.05)
    assert (r["better"], r["worse"], r["equal"]) == (2, 1, 1)
    assert r["rate_a"] == pytest.approx(0.4) and r["rate_b"] == pytest.approx(0.45)
    lo, hi = r["ci95"]
    assert -0.4 <= lo <= 0.05 <= hi <= 0.4
    assert 0.0 < r["wilcoxon_p"] <= 1.0
    # the same cells in another order pair identically; b - a is minus a - b
    rev = paired_positions({"single": a["single"][::-1]}, b, n_bootstrap=2000)
    assert rev["mean_difference"] == pytest.approx(0.05) and rev["better"] == 2
    assert paired_positions(b, a)["mean_difference"] == pytest.approx(-0.05)
    # a constant shift: the bootstrap interval is that shift; a consistent gain over 20 cells is significant
    same = paired_positions(_single_doc([1] * 20), _single_doc([2] * 20), n_bootstrap=500)
    assert same["ci95"] == pytest.approx((0.2, 0.2)) and same["wilcoxon_p"] < 1e-3
    assert paired_positions(a, a)["wilcoxon_p"] is None and paired_positions(a, a)["equal"] == 4


def test_paired_positions_refuses_unpaired_documents():
    from graspkit.core.errors import ParameterError
    from graspkit.eval.report import paired_positions

    a = _single_doc([0, 1, 2])
    with pytest.raises(ParameterError, match="different positions"):
        paired_positions(a, _single_doc([0, 1, 2], objects=["obj0", "obj1", "other"]))
    with pytest.raises(ParameterError, match="repeats position"):
        paired_positions(_single_doc([0, 1], objects=["x", "x"]), a)
    with pytest.raises(ParameterError, match="no single-object"):
        paired_positions({"single": []}, a)


def test_paired_differences_by_hand():
    """Counts and mean by hand; a constant difference has a zero-width interval; all zeros have no
    Wilcoxon p; no units is a ParameterError."""
    from graspkit.core.errors import ParameterError
    from graspkit.eval.report import paired_differences

    r = paired_differences([1.0, 0.0, -1.0, 1.0], n_bootstrap=200)
    assert (r["n"], r["better"], r["worse"], r["equal"]) == (4, 2, 1, 1) and r["mean_difference"] == 0.25
    assert -1.0 <= r["ci95"][0] <= 0.25 <= r["ci95"][1] <= 1.0 and 0.0 < r["wilcoxon_p"] <= 1.0
    assert paired_differences([0.5] * 5, n_bootstrap=50)["ci95"] == (0.5, 0.5)
    assert paired_differences([0.0, 0.0])["wilcoxon_p"] is None
    with pytest.raises(ParameterError, match="no paired units"):
        paired_differences([])


def test_paired_positions_by_material():
    """``materials`` pairs only those classes' cells: the same as pairing documents that hold only
    them; a class a document lacks is refused, naming the ones it has."""
    from graspkit.core.errors import ParameterError
    from graspkit.eval.report import paired_positions

    def doc(successes):
        d = _single_doc(successes)
        for r, m in zip(d["single"], ["transparent", "normal", "transparent", "reflective"]):
            r["material"] = m
        return d

    a, b = doc([0, 1, 2, 5]), doc([1, 1, 4, 3])
    glass = paired_positions(a, b, n_bootstrap=500, materials=["transparent"])
    only = paired_positions({"single": a["single"][0::2]}, {"single": b["single"][0::2]}, n_bootstrap=500)
    # glass cells 0 and 2: d = (0.2, 0.4), mean 0.3, both better; pooled 2/10 -> 5/10
    assert glass["n"] == 2 and glass["mean_difference"] == pytest.approx(0.3) and glass["better"] == 2
    assert glass["rate_a"] == pytest.approx(0.2) and glass["rate_b"] == pytest.approx(0.5)
    assert {k: glass[k] for k in ("n", "mean_difference", "rate_a", "rate_b")} == pytest.approx(
        {k: only[k] for k in ("n", "mean_difference", "rate_a", "rate_b")})  # fmt: skip
    both = paired_positions(a, b, n_bootstrap=500, materials=("normal", "reflective"))
    assert both["n"] == 2 and both["mean_difference"] == pytest.approx(-0.2)
    with pytest.raises(ParameterError, match=r"material \['metal'\].*\['normal', 'reflective', 'transparent'\]"):
        paired_positions(a, b, materials=["metal"])
    # an error names the record's index in the document, not in the filtered list
    rep = doc([0, 1, 2, 5])
    rep["single"][2]["object"] = rep["single"][0]["object"]
    with pytest.raises(ParameterError, match=r"single\[2\] repeats position"):
        paired_positions(rep, b, materials=["transparent"])


def test_paired_positions_by_object_split_and_material():
    """``object_splits`` keeps the cells of those splits, and combines with ``materials``."""
    from graspkit.core.errors import ParameterError
    from graspkit.eval.report import paired_positions

    def doc(successes):
        d = _single_doc(successes)
        for r, m, sp in zip(d["single"], ["transparent", "normal", "transparent", "normal"],
                            ["familiar", "familiar", "unfamiliar", "unfamiliar"], strict=True):  # fmt: skip
            r["material"], r["object_split"] = m, sp
        return d

    a, b = doc([0, 1, 2, 5]), doc([1, 1, 4, 3])
    fam = paired_positions(a, b, n_bootstrap=500, object_splits=["familiar"])  # cells 0, 1: d = (0.2, 0)
    assert fam["n"] == 2 and fam["mean_difference"] == pytest.approx(0.1) and (fam["better"], fam["equal"]) == (1, 1)
    unf_opaque = paired_positions(a, b, n_bootstrap=500, object_splits=["unfamiliar"], materials=["normal"])
    assert unf_opaque["n"] == 1 and unf_opaque["mean_difference"] == pytest.approx(-0.4)  # cell 3: 5 -> 3 of 5
    with pytest.raises(ParameterError, match=r"object_split \['novel'\]"):
        paired_positions(a, b, object_splits=["novel"])


def test_a_comparison_recomputes_the_groups_from_the_stored_records(tmp_path):
    """A results.json whose stored metrics predate a group (here: material by object split, added
    2026-12-25) still gets it in a comparison: job_metrics re-summarizes the records it holds."""
    from graspkit.eval.report import job_metrics, write_comparison

    single = _single("mug_0000", "mug", "normal", "familiar", 12, 9) + _single("jar_0000", "jar", "normal",
                                                                                "unfamiliar", 3, 0)  # fmt: skip
    old = summarize(single, [])
    old["single"]["groups"] = {k: v for k, v in old["single"]["groups"].items() if k.count("/") < 2}
    doc = {**_results(), "metrics": old, "single": single, "clutter": []}
    assert "material/normal/unfamiliar" not in doc["metrics"]["single"]["groups"]
    assert job_metrics(doc)["single"]["groups"]["material/normal/unfamiliar"]["successes"] == 3
    assert job_metrics({"metrics": old}) is old  # no records: the stored metrics
    _job(tmp_path, 0, ["method=monograsp"], doc)
    write_comparison(tmp_path)
    lines = set((tmp_path / "comparison.md").read_text().splitlines())
    assert "| normal, familiar | 70.0 (52.1-83.3) |" in lines and "| normal, unfamiliar | 10.0 (3.5-25.6) |" in lines

"""Results tables of ``graspkit evaluate`` in the paper's layout, and the sweep comparison.

Per job (:func:`write_report`, next to ``results.json``):

* ``results.md`` — success rate (%) per object and averaged, in columns **S** / **Un-S** (seen /
  unseen scene styles) and their mean; averages of familiar / unfamiliar objects; per material
  class (normal / reflective / transparent, and transparent + reflective); clutter completion rates
  per scene size; the analytic check against the physics outcome.
* ``results.csv`` — the same numbers in long form: ``section, row, column, rate, successes,
  trials`` (:func:`result_cells`), rates as fractions in ``[0, 1]``.
* ``results.png`` — a bar plot of the summary cells (drawn with PIL; no matplotlib).

Per sweep (:class:`ComparisonCallback`, a Hydra callback at ``on_multirun_end``): every job's
``results.json`` under the sweep directory, gathered by
:func:`graspkit.train.callbacks.collect_job_metrics` (one record per job directory, failed jobs
included), becomes ``comparison.md`` / ``.csv`` / ``.png`` / ``.json`` with one column per job's
method and each job's overrides and complete config recorded.

Rates are successes / trials with every missing grasp counted as a failed trial; ``-`` marks an
empty cell (nothing of that group was evaluated).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from graspkit.core.errors import ParameterError

__all__ = [
    "PAPER_REFERENCE",
    "SUMMARY_ROWS",
    "Cell",
    "ComparisonCallback",
    "draw_bar_plot",
    "format_comparison_markdown",
    "format_ladder_markdown",
    "format_results_markdown",
    "job_metrics",
    "paired_differences",
    "paired_positions",
    "result_cells",
    "wilson_interval",
    "write_comparison",
    "write_report",
]

STYLE_COLUMNS = (("seen", "S"), ("unseen", "Un-S"))
OBJECT_SPLIT_COLUMNS = ("familiar", "unfamiliar")
"""The ``material`` section's columns by object split (the families trained on, and those held out)."""
MATERIAL_ROWS = (("normal", "normal"), ("reflective", "reflective"), ("transparent", "transparent"),
                 ("challenging", "transparent + reflective"))  # fmt: skip
SUMMARY_ROWS: tuple[tuple[str, str, str], ...] = (
    ("group", "familiar", "S"),
    ("group", "familiar", "Un-S"),
    ("group", "unfamiliar", "S"),
    ("group", "unfamiliar", "Un-S"),
    ("group", "average", "avg"),
    ("material", "normal", "avg"),
    ("material", "reflective", "avg"),
    ("material", "transparent", "avg"),
    ("material", "transparent + reflective", "avg"),
    ("clutter", "4", "completion"),
    ("clutter", "5", "completion"),
    ("clutter", "all", "completion"),
)
"""Cells of the comparison table and the bar plot: ``(section, row, column)`` of :func:`result_cells`."""

PAPER_REFERENCE = (
    "MonoGraspNet paper (real robot, not this simulation): transparent / reflective objects 78.9 % "
    "(MonoGraspNet) vs 28.9 % (depth-based Contact-GraspNet); NeWCRFs monocular depth + Contact-GraspNet "
    "23.3 %; normals ablation on glass 80.0 % with vs 66.7 % without normals."
)


@dataclass(frozen=True)
class Cell:
    """One number of the results: ``rate`` in ``[0, 1]`` (or None) of ``successes`` / ``trials``."""

    section: str
    row: str
    column: str
    rate: float | None
    successes: int | None = None
    trials: int | None = None


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.1f}"


Z_95 = 1.959963984540054
"""The standard normal's 97.5 % quantile: two-sided 95 % intervals."""


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial rate: the ``p`` with ``|s/n - p| <= z sqrt(p (1 - p) / n)``.

    ``(p̂ + z²/2n ± z sqrt(p̂(1 - p̂)/n + z²/4n²)) / (1 + z²/n)`` with ``p̂ = s / n``; unlike the
    normal approximation it stays inside ``[0, 1]`` and is not empty at ``s = 0`` or ``s = n``
    (Wilson 1927; Brown, Cai & DasGupta 2001 recommend it for small ``n``).

    Args:
        successes: ``s``, ``0 <= s <= n``.
        trials: ``n > 0``.
        z: the normal quantile (default: 95 %, two-sided).

    Returns:
        ``(low, high)`` in ``[0, 1]``.

    Raises:
        ParameterError (a ValueError): ``n <= 0``, ``s`` outside ``[0, n]`` or ``z <= 0``.
    """
    s, n = int(successes), int(trials)
    if n <= 0 or not 0 <= s <= n or z <= 0:
        raise ParameterError(f"wilson_interval: need trials > 0, 0 <= successes <= trials and z > 0, got {s}, {n}, {z}")
    p = s / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n)) / denom
    # at s = 0 (s = n) the low (high) root is exactly 0 (1); say so rather than round near it
    low = 0.0 if s == 0 else max(0.0, centre - half)
    high = 1.0 if s == n else min(1.0, centre + half)
    return low, high


def _pct_ci(c: Cell | None) -> str:
    """``rate (low-high)`` in % with the 95 % Wilson interval, ``-`` for an empty cell."""
    if c is None or c.rate is None:
        return "-"
    if not c.trials or c.successes is None:
        return _pct(c.rate)
    lo, hi = wilson_interval(int(c.successes), int(c.trials))
    return f"{100.0 * c.rate:.1f} ({100.0 * lo:.1f}-{100.0 * hi:.1f})"


def _cell(section: str, row: str, column: str, acc: Mapping[str, Any] | None) -> Cell:
    if not acc:
        return Cell(section, row, column, None, 0, 0)
    return Cell(section, row, column, acc.get("rate"), acc.get("successes"), acc.get("trials"))


def job_metrics(doc: Mapping[str, Any]) -> Mapping[str, Any]:
    """A job's metrics from its ``results.json`` document: recomputed by
    :func:`graspkit.eval.protocols.summarize` from the per-position and per-round records the
    document holds (so a comparison of jobs written by an earlier graspkit gets every group of this
    one, e.g. material by object split), else the stored ``metrics``."""
    if isinstance(doc.get("single"), list) and isinstance(doc.get("clutter"), list):
        from graspkit.eval.protocols.summary import summarize

        return summarize(doc["single"], doc["clutter"])
    return doc.get("metrics", {})


def result_cells(metrics: Mapping[str, Any]) -> list[Cell]:
    """Every number of a job's ``metrics`` (:func:`graspkit.eval.protocols.summarize`) as cells.

    Sections: ``object`` (row = object name, columns S / Un-S / avg), ``group`` (rows familiar /
    unfamiliar / average), ``material`` (normal / reflective / transparent / transparent +
    reflective; columns S / Un-S / familiar / unfamiliar / avg), ``clutter`` (row = scene size or
    ``all``; columns ``completion`` and ``grasp_success``; ``successes`` / ``trials`` = objects
    removed / initial and successful / executed grasps).
    """
    single = metrics.get("single", {})
    groups = single.get("groups", {})
    cells: list[Cell] = []
    for o in single.get("objects", []):
        for key, col in STYLE_COLUMNS:
            cells.append(_cell("object", o["object"], col, o.get(key)))
        cells.append(_cell("object", o["object"], "avg", o.get("all")))
    for split in ("familiar", "unfamiliar"):
        for key, col in STYLE_COLUMNS:
            cells.append(_cell("group", split, col, groups.get(f"{split}/{key}")))
        cells.append(_cell("group", split, "avg", groups.get(split)))
    for key, col in STYLE_COLUMNS:
        cells.append(_cell("group", "average", col, groups.get(key)))
    cells.append(_cell("group", "average", "avg", groups.get("overall")))
    for key, row in MATERIAL_ROWS:
        base = "challenging" if key == "challenging" else f"material/{key}"
        for style, col in STYLE_COLUMNS:
            cells.append(_cell("material", row, col, groups.get(f"{base}/{style}")))
        for split in OBJECT_SPLIT_COLUMNS:
            cells.append(_cell("material", row, split, groups.get(f"{base}/{split}")))
        cells.append(_cell("material", row, "avg", groups.get(base)))
    for size, g in metrics.get("clutter", {}).get("groups", {}).items():
        row = "all" if size == "overall" else str(size)
        cells.append(Cell("clutter", row, "completion", g.get("completion_rate"), g.get("removed"), g.get("initial")))
        succ = None if g.get("grasp_success_rate") is None else round(g["grasp_success_rate"] * g["attempts"])
        cells.append(Cell("clutter", row, "grasp_success", g.get("grasp_success_rate"), succ, g.get("attempts")))
    return cells


def _lookup(cells: Sequence[Cell]) -> dict[tuple[str, str, str], Cell]:
    return {(c.section, c.row, c.column): c for c in cells}


# ============================================================================================ one job
def format_results_markdown(results: Mapping[str, Any]) -> str:
    """The Markdown report of one job (``results.json``'s content)."""
    metrics = results["metrics"]
    method = results.get("method", {})
    conf = results.get("config", {})
    cells = _lookup(result_cells(metrics))
    sc, cam, rnd = conf.get("single", {}), conf.get("camera", {}), conf.get("render", {})
    lines = [f"# Grasp evaluation: {method.get('name', '?')}", ""]
    consumes = ", ".join(method.get("consumes", [])) or "?"
    size = f"{cam.get('width', '?')}x{cam.get('height', '?')}"
    lines.append(
        f"Method `{method.get('name', '?')}` consumes {consumes}; seed {conf.get('seed', '?')}; renders {size} px "
        f"at {rnd.get('spp', '?')} spp. Success rates in %; every missing grasp counts as a failed trial."
    )
    objects = metrics.get("single", {}).get("objects", [])
    if objects:
        n = sc.get("positions", "?"), sc.get("grasps_per_position", "?")
        lines += [
            "",
            f"## Single objects ({n[0]} positions x {n[1]} grasps per object and scene split)",
            "",
            "| object | family | material | split | S | Un-S | avg |",
            "|---|---|---|---|---|---|---|",
        ]
        for o in objects:
            vals = " | ".join(_pct(cells[("object", o["object"], c)].rate) for c in ("S", "Un-S", "avg"))
            lines.append(f"| {o['object']} | {o['family']} | {o['material']} | {o['object_split']} | {vals} |")
        for row in ("familiar", "unfamiliar", "average"):
            vals = [_pct(cells[("group", row, c)].rate) for c in ("S", "Un-S", "avg")]
            lines.append(f"| **{row}** | | | | " + " | ".join(vals) + " |")
        lines += ["", "## By material class", "", "| material | S | Un-S | avg | trials |", "|---|---|---|---|---|"]
        for _, row in MATERIAL_ROWS:
            cs = [cells[("material", row, c)] for c in ("S", "Un-S", "avg")]
            lines.append(f"| {row} | " + " | ".join(_pct(c.rate) for c in cs) + f" | {cs[2].trials or 0} |")
        lines += ["", "## By material class and object split", "",
                  "| material | familiar | unfamiliar | familiar trials | unfamiliar trials |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for _, row in MATERIAL_ROWS:
            cs = [cells[("material", row, c)] for c in OBJECT_SPLIT_COLUMNS]
            lines.append(f"| {row} | " + " | ".join(_pct(c.rate) for c in cs) + " | "
                         + " | ".join(str(c.trials or 0) for c in cs) + " |")  # fmt: skip
    clutter = [c for c in cells.values() if c.section == "clutter" and c.column == "completion"]
    if clutter:
        lines += ["", "## Clutter removal", "", "| objects | completion rate | removed / initial | grasp success | "
                  "successes / attempts |", "|---|---|---|---|---|"]  # fmt: skip
        for c in clutter:
            g = cells[("clutter", c.row, "grasp_success")]
            lines.append(f"| {c.row} | {_pct(c.rate)} | {c.successes} / {c.trials} | {_pct(g.rate)} | "
                         f"{g.successes if g.successes is not None else '-'} / {g.trials} |")  # fmt: skip
    agree = metrics.get("analytic_vs_physics", {})
    if agree.get("checked"):
        lines += [
            "",
            "## Analytic check vs physics (executed grasps)",
            "",
            "| analytic \\ physics | success | failure |",
            "|---|---|---|",
            f"| force closure | {agree['both']} | {agree['analytic_only']} |",
            f"| no force closure or rejected | {agree['physics_only']} | {agree['neither']} |",
            "",
            f"Agreement {_pct(agree['agreement'])} % of {agree['checked']} grasps.",
        ]
    return "\n".join(lines) + "\n"


def _csv_text(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else v for v in r])
    return buf.getvalue()


def write_report(results: Mapping[str, Any], out_dir: str | Path, name: str = "results") -> dict[str, Path]:
    """Write ``<name>.md``, ``<name>.csv`` and ``<name>.png`` of one job into ``out_dir``."""
    from graspkit.io import atomic_write_text

    out = Path(out_dir)
    cells = result_cells(results["metrics"])
    paths = {"md": atomic_write_text(out / f"{name}.md", format_results_markdown(results))}
    rows = [(c.section, c.row, c.column, c.rate, c.successes, c.trials) for c in cells]
    paths["csv"] = atomic_write_text(
        out / f"{name}.csv", _csv_text(("section", "row", "column", "rate", "successes", "trials"), rows)
    )
    label = str(results.get("method", {}).get("name", "method"))
    paths["png"] = draw_bar_plot({label: cells}, out / f"{name}.png", title=f"graspkit evaluate: {label}")
    return paths


# ============================================================================================ plot
_COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
            (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))  # fmt: skip


def _label(key: tuple[str, str, str]) -> str:
    section, row, column = key
    if section == "clutter":
        return f"clutter {row}"
    return row if column == "avg" else f"{row} {column}"


def draw_bar_plot(
    series: Mapping[str, Sequence[Cell]],
    path: str | Path,
    *,
    keys: Sequence[tuple[str, str, str]] = SUMMARY_ROWS,
    title: str = "",
) -> Path:
    """A grouped bar plot (PNG) of ``keys`` (x groups) for each series (bars), rates in %.

    Groups no series has a value for are left out; a missing value has no bar.
    """
    from PIL import Image, ImageDraw, ImageFont

    from graspkit.io import atomic_write_bytes

    looked = {name: _lookup(cells) for name, cells in series.items()}
    keys = [k for k in keys if any(k in lk and lk[k].rate is not None for lk in looked.values())]
    names = list(series)
    bar, gap, left, top, plot_h = 22, 16, 44, 40, 260
    group_w = max(64, max(1, len(names)) * bar + gap)
    width = max(360, left + 20 + len(keys) * group_w)
    height = top + plot_h + 60 + 16 * len(names)
    img = Image.new("RGB", (width, height), (255, 255, 255))
    d = ImageDraw.Draw(img)
    font = ImageFont.load_default()
    d.text((left, 10), (title + ": " if title else "") + "success / completion rate (%)", fill=(0, 0, 0), font=font)
    y0 = top + plot_h
    for pct in range(0, 101, 20):
        y = y0 - plot_h * pct / 100
        d.line([(left, y), (width - 10, y)], fill=(225, 225, 225) if pct else (0, 0, 0))
        d.text((8, y - 6), f"{pct:3d}", fill=(0, 0, 0), font=font)
    for g, key in enumerate(keys):
        x = left + 8 + g * group_w
        for s, name in enumerate(names):
            c = looked[name].get(key)
            if c is None or c.rate is None:
                continue
            h = plot_h * max(0.0, min(1.0, float(c.rate)))
            x0 = x + s * bar
            d.rectangle([x0, y0 - h, x0 + bar - 3, y0], fill=_COLOURS[s % len(_COLOURS)])
            d.text((x0, y0 - h - 12), f"{100.0 * c.rate:.0f}", fill=(0, 0, 0), font=font)
        lines: list[str] = []
        for w in _label(key).split():  # wrap the group label to the group's width (~6 px a character)
            if lines and len(lines[-1]) + 1 + len(w) <= group_w // 6:
                lines[-1] += " " + w
            else:
                lines.append(w)
        for i, line in enumerate(lines[:3]):
            d.text((x, y0 + 5 + 11 * i), line, fill=(0, 0, 0), font=font)
    ly = y0 + 44
    for s, name in enumerate(names):
        d.rectangle([left, ly + 16 * s, left + 10, ly + 16 * s + 10], fill=_COLOURS[s % len(_COLOURS)])
        d.text((left + 16, ly + 16 * s), name, fill=(0, 0, 0), font=font)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return atomic_write_bytes(path, buf.getvalue())


# ============================================================================================ sweep
def _job_columns(records: Sequence[Mapping[str, Any]]) -> list[tuple[str, Mapping[str, Any]]]:
    """``(column label, record)`` per job: the method name, made unique with the job number."""
    labels = []
    for r in records:
        doc = r["metrics"]
        method = (doc or {}).get("method", {}).get("name") or r["overrides"].get("method") or "?"
        labels.append(str(method))
    out = []
    for label, r in zip(labels, records, strict=True):
        out.append((label if labels.count(label) == 1 else f"{label} (job {r['job']})", r))
    return out


def format_comparison_markdown(sweep_dir: str | Path, records: Sequence[Mapping[str, Any]]) -> str:
    """The comparison table of a sweep's job records (:func:`graspkit.train.callbacks.collect_job_metrics`)."""
    cols = _job_columns(records)
    looked = {label: _lookup(result_cells(job_metrics(r["metrics"]))) for label, r in cols if r["metrics"]}
    labels = [label for label, _ in cols]
    head = "| | " + " | ".join(labels) + " |"
    rule = "|---" * (1 + len(labels)) + "|"

    def row(key: tuple[str, str, str], title: str) -> str:
        vals = [_pct_ci(looked[lb][key]) if lb in looked and key in looked[lb] else "-" for lb in labels]
        return f"| {title} | " + " | ".join(vals) + " |"

    lines = [f"# Method comparison of the sweep {sweep_dir}", "", f"{len(records)} job(s), one column per job; "
             "success rates in % (every missing grasp is a failed trial) with 95 % Wilson intervals in "
             "parentheses (clutter: of removed / initial objects).", "",
             "## Single objects: success rate", "", head, rule]  # fmt: skip
    for split in ("familiar", "unfamiliar"):
        for _, col in STYLE_COLUMNS:
            lines.append(row(("group", split, col), f"{split}, {col}"))
        lines.append(row(("group", split, "avg"), f"{split}, avg"))
    lines.append(row(("group", "average", "avg"), "**average**"))
    lines += ["", "## By material class", "", head, rule]
    for _, mat in MATERIAL_ROWS:
        lines.append(row(("material", mat, "avg"), mat))
    lines += ["", "## By material class and object split", "", head, rule]
    for _, mat in MATERIAL_ROWS:
        for split in OBJECT_SPLIT_COLUMNS:
            lines.append(row(("material", mat, split), f"{mat}, {split}"))
    objects = list(dict.fromkeys(k[1] for lk in looked.values() for k in lk if k[0] == "object"))
    if objects:
        ohead = "| object | " + " | ".join(f"{lb} S | {lb} Un-S" for lb in labels) + " |"
        lines += ["", "## Per object", "", ohead, "|---" * (1 + 2 * len(labels)) + "|"]
        for name in objects:
            vals = []
            for lb in labels:
                for col in ("S", "Un-S"):
                    c = looked.get(lb, {}).get(("object", name, col))
                    vals.append(_pct(c.rate) if c else "-")
            lines.append(f"| {name} | " + " | ".join(vals) + " |")
    sizes = list(dict.fromkeys(k[1] for lk in looked.values() for k in lk if k[0] == "clutter"))
    if sizes:
        lines += ["", "## Clutter removal: completion rate", "", head, rule]
        lines += [row(("clutter", s, "completion"), f"{s} objects" if s != "all" else "all") for s in sizes]
    ladder = format_ladder_markdown(records)
    if ladder:
        lines += ["", ladder.rstrip("\n")]
    lines += ["", "## Jobs", "", "| column | job | status | overrides | seed | positions x grasps | clutter scenes x "
              "trials | render |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for label, r in cols:
        conf = (r["metrics"] or {}).get("config", {})
        sc, cc = conf.get("single", {}), conf.get("clutter", {})
        cam, rnd = conf.get("camera", {}), conf.get("render", {})
        ov = " ".join(f"{k}={v}" for k, v in r["overrides"].items()) or "-"
        lines.append(
            f"| {label} | {r['job']} | {r['status']} | {ov} | {conf.get('seed', '-')} | "
            f"{sc.get('positions', '-')} x {sc.get('grasps_per_position', '-')} | "
            f"{cc.get('scenes_per_size', '-')} x {cc.get('trials', '-')} | "
            f"{cam.get('width', '-')}x{cam.get('height', '-')} spp {rnd.get('spp', '-')} |"
        )
    lines += ["", "Each job's complete config and method description: comparison.json.", "", f"_{PAPER_REFERENCE}_"]
    return "\n".join(lines) + "\n"


LADDER_ROWS = (("group", "average", "avg", "all single"), ("material", "normal", "avg", "normal"),
               ("material", "transparent", "avg", "transparent"), ("material", "reflective", "avg", "reflective"),
               ("clutter", "all", "completion", "clutter"))  # fmt: skip


def format_ladder_markdown(records: Sequence[Mapping[str, Any]]) -> str:
    """The diagnosis ladder of a sweep's ``ladder=`` jobs (``""`` when there are none).

    One table per base method and checkpoint: the all-ground-truth rung, then each learned stage
    swapped in alone (in the pipeline's data-flow order), then the all-learned rung; success rates
    with 95 % Wilson intervals, and the points each rung loses against the all-ground-truth rung
    (the cost of that learned stage).
    """
    groups: dict[tuple[str, str, str], dict[str, tuple[str, Mapping[str, Any], Mapping[str, Any]]]] = {}
    for label, r in _job_columns(records):
        doc = r["metrics"] or {}
        method = doc.get("method", {})
        info = method.get("ladder")
        if not info:
            continue
        base = str(method.get("name", label)).split("[", 1)[0]
        key = (base, str(method.get("checkpoint", "?")), str(info.get("variant", "")))  # one table per lever setting
        groups.setdefault(key, {})[info["rung"]] = (label, doc, info)
    if not groups:
        return ""
    lines = ["## Diagnosis ladder", "",
             "Each rung replaces stages by ground truth (detector: the oracle's visible keypoints; normals: the "
             "ground-truth normal map; a head field: the nearest label within the oracle radius, else the surface "
             "at the pixel). Success in % with 95 % Wilson intervals; *cost* = points lost against all ground "
             "truth on single objects."]  # fmt: skip
    for (base, ckpt, variant), rungs in groups.items():
        stages = next(iter(rungs.values()))[2]["stages"]
        present = [r for r in ("ground_truth", *stages, "learned") if r in rungs]
        cells = {r: _lookup(result_cells(job_metrics(rungs[r][1]))) for r in present}
        used = [(k, t) for *k, t in LADDER_ROWS
                if any(tuple(k) in cells[r] and cells[r][tuple(k)].rate is not None for r in present)]  # fmt: skip
        title = f"`{base}`, checkpoint `{ckpt}`" + (f", {variant}" if variant else "")
        lines += ["", title, "",
                  "| rung | learned | " + " | ".join(t for _, t in used) + " | cost (points) |",
                  "|---" * (3 + len(used)) + "|"]  # fmt: skip
        top = cells["ground_truth"].get(("group", "average", "avg")) if "ground_truth" in cells else None
        for rung in present:
            avg = cells[rung].get(("group", "average", "avg"))
            cost = "-"
            if top is not None and top.rate is not None and avg is not None and avg.rate is not None:
                cost = f"{100.0 * (top.rate - avg.rate):.1f}"
            learned = "none" if rung == "ground_truth" else "all" if rung == "learned" else rung
            vals = " | ".join(_pct_ci(cells[rung].get(tuple(k))) for k, _ in used)
            lines.append(f"| {rungs[rung][0]} | {learned} | {vals} | {cost} |")
    return "\n".join(lines) + "\n"


def write_comparison(sweep_dir: str | Path, results_file: str = "results.json", name: str = "comparison") -> dict:
    """Merge every job's ``results_file`` under ``sweep_dir`` into ``<name>.md`` / ``.csv`` / ``.png``
    / ``.json`` there. Returns the paths."""
    from graspkit.config.hydra import collect_job_records as collect_job_metrics
    from graspkit.io import atomic_write_json, atomic_write_text

    root = Path(sweep_dir)
    records = collect_job_metrics(root, results_file)
    cols = _job_columns(records)
    paths = {"md": atomic_write_text(root / f"{name}.md", format_comparison_markdown(root, records))}
    keys: list[str] = []
    for r in records:
        keys += [k for k in r["overrides"] if k not in keys]
    rows, series = [], {}
    for label, r in cols:
        cells = result_cells(job_metrics(r["metrics"])) if r["metrics"] else []
        series[label] = cells
        base = [r["job"], label, r["status"], *(r["overrides"].get(k, "") for k in keys)]
        rows += [(*base, c.section, c.row, c.column, c.rate, c.successes, c.trials) for c in cells] or [
            (*base, "", "", "", None, None, None)
        ]
    header = ("job", "label", "status", *keys, "section", "row", "column", "rate", "successes", "trials")
    paths["csv"] = atomic_write_text(root / f"{name}.csv", _csv_text(header, rows))
    paths["png"] = draw_bar_plot(series, root / f"{name}.png", title=f"graspkit evaluate: {root.name}")
    jobs = [{"column": label, "job": r["job"], "dir": r["dir"], "status": r["status"], "overrides": r["overrides"],
             "method": (r["metrics"] or {}).get("method"), "config": (r["metrics"] or {}).get("config")}
            for label, r in cols]  # fmt: skip
    paths["json"] = atomic_write_json(root / f"{name}.json", {"sweep_dir": str(root), "jobs": jobs})
    return paths


class ComparisonCallback(Callback):
    """Hydra callback of ``graspkit evaluate -m``: one comparison table for the sweep (module docstring).

    Args:
        results_file: each job's results file name (relative to its output directory).
        name: base name of the comparison files in the sweep directory.
    """

    def __init__(self, results_file: str = "results.json", name: str = "comparison") -> None:
        self.results_file = results_file
        self.name = name

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        if not sweep_dir.is_dir():
            return
        paths = write_comparison(sweep_dir, self.results_file, self.name)
        print(f"\n{paths['md'].read_text()}\nwrote {', '.join(str(p) for p in paths.values())}")


def load_results(path: str | Path) -> dict[str, Any]:
    """A job's ``results.json``."""
    return json.loads(Path(path).read_text())


POSITION_KEY = ("object", "object_split", "style_split", "position")
"""The fields of a single-object record that name its cell (one object, style split and position)."""


def _single_records(doc: Mapping[str, Any], where: str, materials: Collection[str] | None,
                    object_splits: Collection[str] | None = None) -> list[tuple[int, Mapping[str, Any]]]:  # fmt: skip
    """``(index in doc["single"], record)`` of the single-object records of ``doc``, those of
    ``materials`` and of ``object_splits`` only when given (each must occur)."""
    records = list(enumerate(doc.get("single") or ()))
    for key, values in (("material", materials), ("object_split", object_splits)):
        if values is None:
            continue
        wanted = set(values)
        present = {r.get(key) for _, r in records}
        missing = sorted(wanted - present)
        if missing:
            raise ParameterError(f"{where}: no single-object records of {key} {missing}; "
                                 f"it has {sorted(m for m in present if m is not None)}")  # fmt: skip
        records = [(i, r) for i, r in records if r.get(key) in wanted]
    return records


def _position_rates(records: Sequence[tuple[int, Mapping[str, Any]]], where: str) -> dict[tuple[Any, ...], float]:
    rates: dict[tuple[Any, ...], float] = {}
    for i, r in records:
        key = tuple(r[k] for k in POSITION_KEY)
        if key in rates:
            raise ParameterError(f"{where}: single[{i}] repeats position {dict(zip(POSITION_KEY, key))}")
        n = len(r["trials"])
        if n == 0:
            raise ParameterError(f"{where}: single[{i}] ({dict(zip(POSITION_KEY, key))}) has no trials")
        rates[key] = int(r["successes"]) / n
    if not rates:
        raise ParameterError(f"{where}: no single-object records to pair")
    return rates


def paired_differences(d: Any, *, n_bootstrap: int = 10_000, seed: int = 0) -> dict[str, Any]:
    """Summary of paired differences ``d (n,)`` (one per paired unit: a position, a clutter round).

    Returns:
        ``{"n", "mean_difference": mean d_i, "ci95": (lo, hi) paired bootstrap percentile interval of
        the mean (``n_bootstrap`` resamples of the units, ``seed``), "better": d_i > 0, "worse":
        d_i < 0, "equal": d_i = 0, "wilcoxon_p": two-sided Wilcoxon signed-rank p over the non-zero
        d_i (``None`` when all are zero)}``.
    Raises:
        ParameterError: no differences.
    """
    import numpy as np
    from scipy.stats import wilcoxon

    d = np.asarray(d, dtype=np.float64).reshape(-1)
    if not len(d):
        raise ParameterError("paired_differences: no paired units")
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, len(d), size=(int(n_bootstrap), len(d)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    nonzero = d[d != 0]
    return {
        "n": len(d),
        "mean_difference": float(d.mean()),
        "ci95": (float(lo), float(hi)),
        "better": int((d > 0).sum()),
        "worse": int((d < 0).sum()),
        "equal": int((d == 0).sum()),
        "wilcoxon_p": float(wilcoxon(nonzero).pvalue) if len(nonzero) else None,
    }


def paired_positions(
    a: Mapping[str, Any],
    b: Mapping[str, Any],
    *,
    n_bootstrap: int = 10_000,
    seed: int = 0,
    names: tuple[str, str] = ("a", "b"),
    materials: Collection[str] | None = None,
    object_splits: Collection[str] | None = None,
) -> dict[str, Any]:
    """The single-object difference ``b - a`` of two ``results.json`` documents, paired by position.

    Two evaluate jobs of one protocol and seed meet the same scenes (object, pose, camera, style and
    render seed per cell), so their outcomes pair over the cells :data:`POSITION_KEY`. Each cell's
    rate is successes / trials (missing grasps are failed trials); the difference of the two rates
    per cell is ``d_i``. ``materials`` (e.g. ``("transparent",)``) keeps only the cells of objects of
    those material classes (a record's ``material``), in the pairing and in the pooled rates;
    ``object_splits`` (``("familiar",)``: the families trained on, ``("unfamiliar",)``: those held
    out) likewise by a record's ``object_split``.

    Returns:
        ``{"n": cells, "mean_difference": mean d_i (fraction), "ci95": (lo, hi) paired bootstrap
        percentile interval of the mean (``n_bootstrap`` resamples of the cells, ``seed``),
        "better": cells with d_i > 0, "worse": d_i < 0, "equal": d_i = 0, "wilcoxon_p": the two-sided
        Wilcoxon signed-rank p over the non-zero d_i (``None`` when all are zero),
        "rate_a", "rate_b": the pooled rates}``.
    Raises:
        ParameterError: a document without single-object records, a repeated position, two
            documents whose positions differ (they were not run on the same protocol and seed), or
            a requested material a document has no record of.
    """
    recs_a = _single_records(a, names[0], materials, object_splits)
    recs_b = _single_records(b, names[1], materials, object_splits)
    ra, rb = _position_rates(recs_a, names[0]), _position_rates(recs_b, names[1])
    if ra.keys() != rb.keys():
        only_a, only_b = sorted(ra.keys() - rb.keys()), sorted(rb.keys() - ra.keys())
        raise ParameterError(
            f"{names[0]} and {names[1]} have different positions (not the same protocol and seed): "
            f"{len(only_a)} only in {names[0]} (first {only_a[:2]}), "
            f"{len(only_b)} only in {names[1]} (first {only_b[:2]})"
        )
    keys = sorted(ra)
    summary = paired_differences([rb[k] - ra[k] for k in keys], n_bootstrap=n_bootstrap, seed=seed)

    def pooled(records: Sequence[tuple[int, Mapping[str, Any]]]) -> float:
        return sum(int(r["successes"]) for _, r in records) / sum(len(r["trials"]) for _, r in records)

    return {**summary, "rate_a": pooled(recs_a), "rate_b": pooled(recs_b)}

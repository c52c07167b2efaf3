"""Hydra callback of ``graspkit train -m``: one comparable metrics table for a whole sweep.

``conf/train.yaml`` configures it under ``hydra.callbacks``; at ``on_multirun_end`` (after every
job, whatever the launcher: basic, joblib, submitit) it gathers each job's ``metrics.json`` under
the sweep directory and writes ``metrics_table.md`` and ``metrics_table.csv`` there, one row per
job with the job's overrides as columns (from ``metrics.json``'s ``overrides``, else the job's
``.hydra/overrides.yaml``; the Markdown shows the overrides that differ between jobs as columns
and lists the shared ones once, the CSV has them all). Job directories without a ``metrics.json``
(a failed or interrupted job) get a row saying so rather than being left out. This module imports
no torch.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from graspkit.config.hydra import collect_job_records

__all__ = ["MetricsTableCallback", "collect_job_metrics", "write_metrics_table"]


def collect_job_metrics(sweep_dir: str | Path, metrics_file: str = "metrics.json") -> list[dict[str, Any]]:
    """One record per job directory under ``sweep_dir`` (:func:`graspkit.config.hydra.collect_job_records`
    with the training jobs' ``metrics.json``)."""
    return collect_job_records(sweep_dir, metrics_file)


def write_metrics_table(
    sweep_dir: str | Path, metrics_file: str = "metrics.json", name: str = "metrics_table"
) -> tuple[Path, Path]:
    """Write ``<name>.md`` (one table per material class, overall first) and ``<name>.csv`` (every
    ``class/metric``) in ``sweep_dir``. Returns the two paths."""
    from graspkit.eval.metrics import CLASS_NAMES, METRIC_HEADERS, METRIC_NAMES, flatten_metrics
    from graspkit.io import atomic_write_text

    root = Path(sweep_dir)
    records = collect_job_metrics(root, metrics_file)
    keys: list[str] = []
    for r in records:
        keys += [k for k in r["overrides"] if k not in keys]
    radius = next((r["metrics"].get("radius_px") for r in records if r["metrics"]), None)
    cols = ["n_gt", "n_det", *METRIC_NAMES]
    heads = [METRIC_HEADERS[c][0].replace("@r", f"@{radius:g}px" if radius is not None else "") for c in cols]

    # the Markdown table shows the overrides that differ between jobs; the shared ones are listed once
    varying = [k for k in keys if len({r["overrides"].get(k) for r in records}) > 1]
    shared = [f"`{k}={records[0]['overrides'][k]}`" for k in keys if k not in varying]
    lines = [f"# Metrics of the sweep {root}", "", f"{len(records)} job(s); metrics on each job's held-out root."]
    if shared:
        lines += ["", "Overrides shared by every job: " + " ".join(shared)]
    for cls in CLASS_NAMES:
        lines += [
            "",
            f"## {cls}",
            "",
            "| job | " + " | ".join([*varying, *heads]) + " |",
            "|---" * (1 + len(varying) + len(cols)) + "|",
        ]
        for r in records:
            cells = [r["overrides"].get(k, "") for k in varying]
            if r["metrics"] is None:
                cells += [r["status"]] + [""] * (len(cols) - 1)
            else:
                row = r["metrics"]["metrics"].get(cls, {})
                cells += ["-" if row.get(c) is None else format(row[c], METRIC_HEADERS[c][1]) for c in cols]
            lines.append(f"| {r['job']} | " + " | ".join(cells) + " |")
    md = atomic_write_text(root / f"{name}.md", "\n".join(lines) + "\n")

    flat_keys: list[str] = []
    flats = []
    for r in records:
        flat = flatten_metrics(r["metrics"]) if r["metrics"] is not None else {}
        flats.append(flat)
        flat_keys += [k for k in flat if k not in flat_keys]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["job", "status", *keys, *flat_keys])
    for r, flat in zip(records, flats):
        w.writerow([r["job"], r["status"], *(r["overrides"].get(k, "") for k in keys),
                    *("" if flat.get(k) is None else flat[k] for k in flat_keys)])  # fmt: skip
    csv_path = atomic_write_text(root / f"{name}.csv", buf.getvalue())
    return md, csv_path


class MetricsTableCallback(Callback):
    """Write the sweep's metrics table at the end of a multirun (see the module docstring).

    Args:
        metrics_file: each job's metrics file name (relative to its output directory).
        name: base name of the table files in the sweep directory.
    """

    def __init__(self, metrics_file: str = "metrics.json", name: str = "metrics_table") -> None:
        self.metrics_file = metrics_file
        self.name = name

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        if not sweep_dir.is_dir():
            return
        md, csv_path = write_metrics_table(sweep_dir, self.metrics_file, self.name)
        print(f"\n{md.read_text()}\nwrote {md} and {csv_path}")

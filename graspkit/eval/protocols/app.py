"""The ``graspkit evaluate`` app: run the configured protocols with a method and write
``results.json`` and the report (:func:`run_evaluation`), the Hydra task (:func:`evaluate_task`)
and its objective, and ``python -m graspkit.eval.protocols`` (:func:`main`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from graspkit.core.errors import ConfigError
from graspkit.eval.protocols.clutter import run_clutter_protocol
from graspkit.eval.protocols.config import EvaluateConfig
from graspkit.eval.protocols.scenes import SceneSetup
from graspkit.eval.protocols.single import run_single_protocol
from graspkit.eval.protocols.summary import summarize


def run_evaluation(
    conf: EvaluateConfig, method: Any, output_dir: str | Path | None = None, overrides: Sequence[str] = ()
) -> dict[str, Any]:
    """Run the configured protocols with ``method``; write ``results.json`` (summary under
    ``metrics``, every record, the config and the method) and the report files
    (:func:`graspkit.eval.report.write_report`) into ``output_dir`` when given."""
    from graspkit import __version__

    setup = SceneSetup.from_config(conf)
    if conf.rank_data:
        if not hasattr(method, "rank_log"):
            raise ConfigError(f"rank_data: method {method.name!r} is not a pipeline (it has no ranking features)")
        keep = int(getattr(getattr(method, "pipeline", None), "max_grasps", 0) or 0)
        if keep:
            raise ConfigError(f"rank_data: method {method.name!r} returns at most {keep} grasps per image "
                              "(max_grasps); rank data executes every grasp: "
                              "add method.options.max_grasps=0")  # fmt: skip
        method.rank_log = []
    t0 = time.perf_counter()
    single = run_single_protocol(conf, method, setup, conf.progress) if conf.protocol in ("single", "both") else []
    t1 = time.perf_counter()
    rank_data = rank_data_arrays(single, method.rank_log) if conf.rank_data else None
    if conf.rank_data:
        method.rank_log = []
    clutter = run_clutter_protocol(conf, method, setup, conf.progress) if conf.protocol in ("clutter", "both") else []
    clutter_rank_data = clutter_rank_data_arrays(clutter, method.rank_log) if conf.rank_data and clutter else None
    t2 = time.perf_counter()
    results = {
        "format": "graspkit-evaluate",
        "version": 1,
        "graspkit_version": __version__,
        "method": method.describe(),
        "overrides": list(overrides),
        "config": conf.model_dump(mode="json"),
        "seconds": {"single": t1 - t0, "clutter": t2 - t1},
        "metrics": summarize(single, clutter),
        "single": single,
        "clutter": clutter,
    }
    if output_dir is not None:
        from graspkit.eval.report import write_report
        from graspkit.io import atomic_write_json

        out = Path(output_dir)
        atomic_write_json(out / "results.json", _jsonable(results))
        write_report(results, out)
        from graspkit.pipeline.ranking import save_rank_data

        if rank_data is not None and single:
            save_rank_data(out / "rank_data.npz", *rank_data)
        if clutter_rank_data is not None:
            save_rank_data(out / "rank_data_clutter.npz", *clutter_rank_data)
    return results


def rank_data_arrays(
    records: Sequence[Mapping[str, Any]], features: Sequence[np.ndarray] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x (N, F), y (N,), group (N,))``: the ranking features of every executed single-object
    grasp (trial ``rank`` = row of its image's features), its success and its record's index.
    Missing trials (no grasp) are left out.

    Raises:
        ConfigError: a feature list that does not match the records (one array per record).
    """
    from graspkit.pipeline.ranking import RANK_FEATURES

    if features is None or len(features) != len(records):
        raise ConfigError(f"rank_data: {0 if features is None else len(features)} feature arrays for {len(records)} "
                          "single-object records")  # fmt: skip
    xs, ys, gs = [], [], []
    for i, (rec, feats) in enumerate(zip(records, features, strict=True)):
        for t in rec["trials"]:
            r = t.get("rank")
            if r is None or r < 0 or r >= len(feats):
                continue
            xs.append(feats[r])
            ys.append(int(bool(t["success"])))
            gs.append(i)
    x = np.stack(xs) if xs else np.zeros((0, len(RANK_FEATURES)))
    return x, np.asarray(ys, dtype=np.int8), np.asarray(gs, dtype=np.int64)


def clutter_rank_data_arrays(
    rounds: Sequence[Mapping[str, Any]], features: Sequence[np.ndarray] | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x (N, F), y (N,), group (N,))`` of a clutter protocol run with ``rank_data``: the ranking
    features of every grasp of every attempt (one feature array per attempt, in the order the
    attempts ran) with its outcome from the attempt's scene (``"every_grasp"``,
    :func:`graspkit.eval.protocols.clutter.run_clutter_round`); ``group`` numbers the attempts.

    Raises:
        ConfigError: feature arrays that do not match the attempts (count or rows).
    """
    from graspkit.pipeline.ranking import RANK_FEATURES

    attempts = [a for r in rounds for a in r["attempts"]]
    if features is None or len(features) != len(attempts):
        raise ConfigError(f"rank_data: {0 if features is None else len(features)} feature arrays for "
                          f"{len(attempts)} clutter attempts")  # fmt: skip
    xs, ys, gs = [], [], []
    for i, (a, feats) in enumerate(zip(attempts, features, strict=True)):
        every = a.get("every_grasp")
        if every is None:
            continue
        if len(every) != len(feats):
            raise ConfigError(f"rank_data: clutter attempt {i} has {len(feats)} feature rows for {len(every)} grasps")
        xs.append(np.asarray(feats, dtype=np.float64))
        ys.append(np.asarray(every, dtype=np.int8))
        gs.append(np.full(len(every), i, dtype=np.int64))
    if not xs:
        return np.zeros((0, len(RANK_FEATURES))), np.zeros(0, np.int8), np.zeros(0, np.int64)
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def objective(metrics: Mapping[str, Any]) -> float:
    """The number the app returns (for sweepers): the overall single-object success rate, else the
    clutter completion rate, else ``nan``."""
    s = metrics["single"]["groups"].get("overall", {}).get("rate")
    if s is not None:
        return float(s)
    c = metrics["clutter"]["groups"].get("overall", {}).get("completion_rate")
    return float(c) if c is not None else float("nan")


def evaluate_task(cfg: DictConfig | Mapping[str, Any]) -> float:
    """The ``graspkit evaluate`` Hydra task: validate (:class:`EvaluateConfig`), build the method,
    run the protocols, write ``results.json`` / ``results.md`` / ``results.csv`` / ``results.png``
    to ``output_dir`` (default the Hydra job directory), print the table.

    Returns:
        :func:`objective` of the metrics.

    Raises:
        ConfigError: an invalid config (every problem with its key path), a learned method
            without a model (naming the command that makes one), or no output directory.
        FrameError: a grasp not in the base frame (see ``Raises`` of :func:`execute_grasps`).
    """
    from graspkit.config import validate_config
    from graspkit.config.hydra import hydra_overrides, job_output_dir
    from graspkit.eval.methods import build_method
    from graspkit.eval.report import format_results_markdown

    conf = validate_config(EvaluateConfig, cfg)
    out = job_output_dir(conf.output_dir, "output_dir")
    if conf.threads is not None:
        import torch

        torch.set_num_threads(conf.threads)
    method = build_method(conf.method.name, conf.method.options, conf.models)
    results = run_evaluation(conf, method, out, overrides=hydra_overrides())
    print(format_results_markdown(results))
    print(f"\nwrote {out / 'results.json'} (+ results.md, results.csv, results.png)")
    return objective(results["metrics"])


def main(args: list[str] | None = None) -> Any:
    """``python -m graspkit.eval.protocols [overrides] [-m]``: :func:`evaluate_task` under
    ``hydra.main`` with ``conf/evaluate.yaml``."""
    import sys

    from graspkit.config.hydra import run_hydra_app

    return run_hydra_app("evaluate", evaluate_task, sys.argv[1:] if args is None else args)

"""The Hydra application glue every graspkit app shares (one home; no app imports the CLI).

* :func:`run_hydra_app`: run a task under ``hydra.main`` with the packaged primary config, as if
  ``graspkit <app> overrides...`` had been typed (the CLI and the ``python -m graspkit.<pkg>``
  entry points both call it).
* :func:`job_output_dir`: **the** output-directory rule of every app: the configured directory
  when one is given, else the running Hydra job's directory, else a :class:`ConfigError`.
* :func:`hydra_output_dir`, :func:`hydra_overrides`: the running job's directory and overrides.
* :data:`RENAMED_KEYS`, :func:`check_renamed_keys`: a key that was renamed (``out_dir`` is
  ``output_dir`` in every app) fails with a :class:`ConfigError` naming its new name, before
  Hydra would report it as merely unknown.
* :func:`collect_job_records`: one record per job directory of a multirun sweep (the sweep
  callbacks' tables are built from it).

This module imports Hydra but no torch and no app.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from graspkit.core.errors import ConfigError

#: Top-level config keys that were renamed: old name -> new name (every app's).
RENAMED_KEYS: dict[str, str] = {"out_dir": "output_dir"}


def check_renamed_keys(keys: Sequence[str]) -> None:
    """Refuse a renamed key among ``keys`` (config keys, or ``key=value`` overrides, ``+``/``~``
    prefixes allowed).

    Raises:
        ConfigError: ``"out_dir= was renamed output_dir="``, for the first renamed key.
    """
    for key in _override_pairs(list(keys)):
        if key in RENAMED_KEYS:
            new = RENAMED_KEYS[key]
            raise ConfigError(f"{key}= was renamed {new}=; use {new}=<directory>")


def run_hydra_app(
    config_name: str, task: Callable[[Any], Any], overrides: Sequence[str], prog: str | None = None
) -> Any:
    """Run ``task`` under ``hydra.main`` with ``pkg://graspkit.conf/<config_name>.yaml`` and the
    component config groups filled from the registry; ``overrides`` as on a command line
    (``-m`` for multirun). ``prog`` names the command in Hydra's help (default
    ``graspkit <config_name>``).

    A single run hands the task's exception back to the caller unprinted (Hydra would print its
    own traceback and exit 1; the CLI reports it as one line); a sweep keeps Hydra's handling
    (its first failure stops it).

    Raises:
        ConfigError: an override of a renamed key (:func:`check_renamed_keys`).
    """
    import functools
    import os

    import hydra

    from graspkit.config.store import CONFIG_PATH, register_component_configs

    check_renamed_keys(overrides)
    register_component_configs()
    multirun = any(o in ("-m", "--multirun") for o in overrides)
    failure: list[BaseException] = []

    @functools.wraps(task)
    def guarded(cfg: Any) -> Any:
        try:
            return task(cfg)
        except Exception as exc:
            if multirun:
                raise
            failure.append(exc)
            return None

    main = hydra.main(config_path=CONFIG_PATH, config_name=config_name, version_base="1.3")(guarded)
    saved, saved_env = sys.argv, os.environ.get("HYDRA_FULL_ERROR")
    sys.argv = [prog or f"graspkit {config_name}", *overrides]
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        result = main()
        if failure:
            raise failure[0]
        return result
    finally:
        sys.argv = saved
        if saved_env is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved_env


def hydra_output_dir() -> Path | None:
    """The running Hydra job's output directory, or None outside a Hydra job (e.g. ``compose``)."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return None
    return Path(HydraConfig.get().runtime.output_dir)


def hydra_overrides() -> list[str]:
    """The job's task overrides (``key=value`` strings), empty outside a Hydra job."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return []
    return [str(o) for o in HydraConfig.get().overrides.task]


def job_output_dir(configured: str | Path | None, key: str) -> Path:
    """Where an app writes: ``configured`` when set, else the Hydra job's directory.

    Raises:
        ConfigError: naming ``key`` when nothing is configured and no Hydra job is running.
    """
    if configured:
        return Path(configured)
    out = hydra_output_dir()
    if out is None:
        raise ConfigError(f"{key}: null and no Hydra job is running; set {key}=<directory>")
    return out


def _override_pairs(overrides: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for o in overrides:
        key, sep, value = str(o).partition("=")
        key = key.lstrip("+~")
        out[key] = value if sep else ""
    return out


def _job_overrides(job_dir: Path, doc: dict[str, Any] | None) -> list[str]:
    if doc is not None and isinstance(doc.get("overrides"), list) and doc["overrides"]:
        return [str(o) for o in doc["overrides"]]
    p = job_dir / ".hydra" / "overrides.yaml"
    if p.is_file():
        from omegaconf import OmegaConf

        return [str(o) for o in OmegaConf.load(p)]
    return []


def _sort_key(rel: str) -> tuple:
    return tuple((0, int(part), "") if part.isdigit() else (1, 0, part) for part in Path(rel).parts)


def collect_job_records(sweep_dir: str | Path, results_file: str = "metrics.json") -> list[dict[str, Any]]:
    """One record per job directory under ``sweep_dir``: ``{"job", "dir", "overrides": {key: value},
    "metrics": the job's results document or None, "status"}``, sorted by job number.

    A job directory is one with ``.hydra/overrides.yaml`` or a ``results_file``; a job without a
    readable ``results_file`` (failed, interrupted) gets a record saying so, never left out.
    """
    root = Path(sweep_dir)
    job_dirs = {p.parent.parent for p in root.rglob(".hydra/overrides.yaml")}
    job_dirs |= {p.parent for p in root.rglob(results_file)}
    records = []
    for d in sorted(job_dirs, key=lambda p: _sort_key(str(p.relative_to(root)))):
        doc = None
        status = "ok"
        mf = d / results_file
        if mf.is_file():
            try:
                doc = json.loads(mf.read_text())
            except (OSError, ValueError) as exc:
                status = f"unreadable {results_file}: {exc}"
        else:
            status = f"no {results_file}"
        rel = str(d.relative_to(root)) or "."
        records.append(
            {
                "job": rel,
                "dir": str(d),
                "overrides": _override_pairs(_job_overrides(d, doc)),
                "metrics": doc if doc is not None and "metrics" in doc else None,
                "status": status if doc is None or "metrics" in doc else f"{results_file} has no metrics",
            }
        )
    return records


__all__ = [
    "RENAMED_KEYS",
    "check_renamed_keys",
    "collect_job_records",
    "hydra_output_dir",
    "hydra_overrides",
    "job_output_dir",
    "run_hydra_app",
]

"""The ``graspkit train`` Hydra app: :func:`train_task` (registered by :mod:`graspkit.cli`; also
runnable as ``python -m graspkit.train [overrides] [-m]``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from graspkit.config import validate_config
from graspkit.core.errors import ConfigError
from graspkit.train.config import TrainConfig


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


def train_task(cfg: DictConfig) -> float:
    """Validate ``cfg`` (:class:`TrainConfig`), train, evaluate, return the objective metric.

    Outputs go to ``cfg.output_dir`` or, when that is null, the Hydra job's output directory
    (``HydraConfig.get().runtime.output_dir``). Prints the held-out metrics table.

    Returns:
        ``metrics["overall"][eval.objective]`` (default the depth RMSE in m); ``inf`` when the run
        stopped at ``train.max_steps``, was not evaluated, or the metric is undefined.
    Raises:
        ConfigError: an invalid config (every problem listed with its key path), or no output
            directory (``output_dir`` null outside a Hydra job).
    """
    from graspkit.train.trainer import run_training

    conf = validate_config(TrainConfig, cfg)
    out = Path(conf.output_dir) if conf.output_dir else hydra_output_dir()
    if out is None:
        raise ConfigError("output_dir: null and no Hydra job is running; set output_dir=<directory>")
    result = run_training(conf, out, overrides=hydra_overrides())
    return result.objective


def main(args: list[str] | None = None) -> Any:
    """``python -m graspkit.train``: this app under ``hydra.main`` (``sys.argv`` overrides)."""
    import sys

    from graspkit.cli import run_hydra_app

    return run_hydra_app("train", sys.argv[1:] if args is None else args)

"""The ``graspkit train`` Hydra app: :func:`train_task` (dispatched by :mod:`graspkit.cli`; also
runnable as ``python -m graspkit.train [overrides] [-m]``). The Hydra glue is
:mod:`graspkit.config.hydra`."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig

from graspkit.config import validate_config
from graspkit.config.hydra import hydra_output_dir, hydra_overrides, job_output_dir, run_hydra_app
from graspkit.train.config import TrainConfig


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
    out = job_output_dir(conf.output_dir, "output_dir")
    result = run_training(conf, out, overrides=hydra_overrides())
    return result.objective


def main(args: list[str] | None = None) -> Any:
    """``python -m graspkit.train``: this app under ``hydra.main`` (``sys.argv`` overrides)."""
    import sys

    return run_hydra_app("train", train_task, sys.argv[1:] if args is None else args)


__all__ = ["hydra_output_dir", "hydra_overrides", "main", "train_task"]

"""Training of the MonoGraspNet pipeline's components, stage by stage (``graspkit train``).

* :func:`graspkit.train.app.train_task` — the Hydra app (config ``graspkit/conf/train.yaml``);
* :func:`graspkit.train.trainer.run_training` — the same from a validated :class:`TrainConfig`;
* :func:`graspkit.train.checkpoint.load_pipeline` — a trained pipeline back from its directory;
* :class:`graspkit.train.callbacks.MetricsTableCallback` — the multirun metrics table.

Names are imported lazily so that importing a light submodule (``callbacks``, ``config``) does not
import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "train_task": "graspkit.train.app",
    "run_training": "graspkit.train.trainer",
    "TrainResult": "graspkit.train.trainer",
    "TrainConfig": "graspkit.train.config",
    "load_pipeline": "graspkit.train.checkpoint",
    "save_model": "graspkit.train.checkpoint",
    "CheckpointError": "graspkit.train.checkpoint",
    "MetricsTableCallback": "graspkit.train.callbacks",
    "write_metrics_table": "graspkit.train.callbacks",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'graspkit.train' has no attribute {name!r}")

"""Checkpoints and saved models of ``graspkit train``; :func:`load_pipeline` for inference.

Layout of a run's output directory::

    <output_dir>/
      config.json                     the resolved, validated job configuration
      checkpoints/
        latest.json                   {"name": ..., "position": {...}}: the newest complete checkpoint
        step_000000123/
          weights.safetensors         every pipeline weight, keys prefixed by component
                                      ("detector.", "normal_source.", "head.")
          config.json                 {"format", "version", "pipeline": PipelineConfig, "train": TrainConfig}
          state.pt                    position (stage, epoch, batch, global step), optimizer and
                                      scheduler state of the current stage, RNG states, history
      model/                          the final model: weights.safetensors + config.json
      metrics.json, metrics.md        evaluation on the held-out root
      tensorboard/                    SummaryWriter event files

Every file is written with :func:`graspkit.io.atomic_write` (temporary file + rename); a
checkpoint's ``config.json`` — written after its weights and state — carries the sha256 of both
(:mod:`graspkit.pipeline.checkpoint`, verified on every load); a checkpoint becomes the one resumed
from only when ``latest.json`` — written last — names it, so an interruption at any moment leaves
the previous checkpoint usable.

Loading a saved pipeline lives in :mod:`graspkit.pipeline.checkpoint` (inference and evaluation
do not depend on training); its names are re-exported here.
"""

from __future__ import annotations

import io
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from graspkit.core.errors import ConfigError
from graspkit.io import atomic_write_json
from graspkit.pipeline.checkpoint import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    FORMAT,
    LATEST_FILE,
    MODEL_DIR,
    STATE_FILE,
    VERSION,
    WEIGHTS_FILE,
    CheckpointConfigError,
    CheckpointError,
    config_document,
    latest_checkpoint,
    load_pipeline,
    load_state_dict_strict,
    load_weights,
    read_config,
    resolve_model_dir,
    save_model,
    save_weights,
    stamp_checkpoint,
    verified_bytes,
    verify_checkpoint,
)

__all__ = [
    "CHECKPOINT_DIR",
    "CONFIG_FILE",
    "FORMAT",
    "LATEST_FILE",
    "MODEL_DIR",
    "STATE_FILE",
    "VERSION",
    "WEIGHTS_FILE",
    "CheckpointConfigError",
    "CheckpointError",
    "Checkpointer",
    "checkpoint_name",
    "config_document",
    "latest_checkpoint",
    "load_pipeline",
    "load_state_dict_strict",
    "load_weights",
    "read_config",
    "resolve_model_dir",
    "save_model",
    "save_weights",
    "stamp_checkpoint",
    "verify_checkpoint",
]


def _torch_bytes(obj: Any) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


# ----------------------------------------------------------------------------------- checkpoints
class Checkpointer:
    """The ``checkpoints/`` directory of a run: numbered checkpoints and ``latest.json``.

    Args:
        root: the directory.
        keep: how many checkpoints to keep (older ones are deleted after a new one is complete).
    """

    def __init__(self, root: str | os.PathLike, keep: int = 2) -> None:
        if keep < 1:
            raise ConfigError(f"keep: must be >= 1, got {keep}")
        self.root = Path(root)
        self.keep = int(keep)

    def latest(self) -> Path | None:
        """The newest complete checkpoint, or None when there is none."""
        return latest_checkpoint(self.root)

    def save(self, name: str, pipeline: nn.Module, config: Mapping[str, Any], state: Mapping[str, Any]) -> Path:
        """Write checkpoint ``name`` (weights, ``state``, then the config with the digests of both),
        then point ``latest.json`` at it."""
        d = self.root / name
        d.mkdir(parents=True, exist_ok=True)
        save_model(d, pipeline, config, extra_files={STATE_FILE: _torch_bytes(dict(state))})
        atomic_write_json(self.root / LATEST_FILE, {"name": name, "position": state.get("position", {})})
        self._prune(keep_name=name)
        return d

    def load_state(self, directory: str | os.PathLike) -> dict[str, Any]:
        """The ``state.pt`` of a checkpoint (sha256 checked against its ``config.json``; ``weights_only``
        loading: tensors and plain containers)."""
        p = Path(directory) / STATE_FILE
        data = verified_bytes(directory, STATE_FILE)
        try:
            return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
        except Exception as exc:
            raise CheckpointError(f"{p}: unreadable ({exc})") from exc

    def _prune(self, keep_name: str) -> None:
        dirs = sorted(p for p in self.root.iterdir() if p.is_dir() and p.name.startswith("step_"))
        stale = [p for p in dirs if p.name != keep_name][: max(0, len(dirs) - self.keep)]
        for p in stale:
            shutil.rmtree(p, ignore_errors=True)


def checkpoint_name(global_step: int, suffix: str = "") -> str:
    """``step_000000123`` (sortable by name), optionally suffixed (``step_000000123_final``)."""
    return f"step_{global_step:09d}{'_' + suffix if suffix else ''}"

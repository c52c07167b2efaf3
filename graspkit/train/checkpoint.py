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
checkpoint becomes the one resumed from only when ``latest.json`` — written last — names it, so an
interruption at any moment leaves the previous checkpoint usable.
"""

from __future__ import annotations

import io
import json
import os
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from graspkit.core.errors import ConfigError, GraspkitError
from graspkit.io import atomic_write_bytes, atomic_write_json

WEIGHTS_FILE = "weights.safetensors"
CONFIG_FILE = "config.json"
STATE_FILE = "state.pt"
LATEST_FILE = "latest.json"
MODEL_DIR = "model"
CHECKPOINT_DIR = "checkpoints"
FORMAT = "graspkit-pipeline"
VERSION = 1


class CheckpointError(GraspkitError, ValueError):
    """A checkpoint or model directory is missing, incomplete or does not fit the pipeline."""


# ----------------------------------------------------------------------------------- weights
def save_weights(path: str | os.PathLike, module: nn.Module, metadata: Mapping[str, str] | None = None) -> Path:
    """``module.state_dict()`` as one safetensors file (atomic), tensors copied to the CPU."""
    from safetensors.torch import save

    # clone: safetensors refuses tensors that share storage; the copy also detaches from the device
    tensors = {k: v.detach().to("cpu", copy=True).contiguous() for k, v in module.state_dict().items()}
    return atomic_write_bytes(path, save(tensors, metadata={"format": "pt", **dict(metadata or {})}))


def load_weights(path: str | os.PathLike, device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """The tensors of a safetensors file."""
    from safetensors.torch import load_file

    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: no such weights file")
    return load_file(str(p), device=str(device))


def load_state_dict_strict(module: nn.Module, state: Mapping[str, torch.Tensor], where: str) -> None:
    """``module.load_state_dict(state, strict=True)`` with a :class:`CheckpointError` listing the mismatch."""
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{where}: weights do not fit the pipeline built from its config: {exc}") from exc


def _torch_bytes(obj: Any) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def config_document(pipeline_config: Mapping[str, Any], train_config: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``config.json`` of a checkpoint or model directory."""
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "pipeline": dict(pipeline_config)}
    if train_config is not None:
        doc["train"] = dict(train_config)
    return doc


def save_model(directory: str | os.PathLike, pipeline: nn.Module, config: Mapping[str, Any]) -> Path:
    """Write ``weights.safetensors`` and ``config.json`` (a :func:`config_document`) into ``directory``."""
    d = Path(directory)
    save_weights(d / WEIGHTS_FILE, pipeline)
    atomic_write_json(d / CONFIG_FILE, dict(config))
    return d


def _model_dir(path: Path) -> Path:
    """Resolve a run directory, a ``checkpoints`` directory or a model/checkpoint directory."""
    if (path / WEIGHTS_FILE).is_file():
        return path
    if (path / MODEL_DIR / WEIGHTS_FILE).is_file():
        return path / MODEL_DIR
    for ckpts in (path, path / CHECKPOINT_DIR):
        latest = Checkpointer(ckpts).latest()
        if latest is not None:
            return latest
    raise CheckpointError(
        f"{path}: no {WEIGHTS_FILE} here, in {MODEL_DIR}/ or in a checkpoint listed by {CHECKPOINT_DIR}/{LATEST_FILE}"
    )


def read_config(directory: str | os.PathLike) -> dict[str, Any]:
    """The ``config.json`` of a model/checkpoint directory, checked for format and version."""
    p = Path(directory) / CONFIG_FILE
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError as exc:
        raise CheckpointError(f"{p}: missing") from exc
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{p}: unreadable ({exc})") from exc
    if doc.get("format") != FORMAT or doc.get("version") != VERSION or "pipeline" not in doc:
        raise CheckpointError(f"{p}: not a {FORMAT} v{VERSION} config (format={doc.get('format')!r})")
    return doc


def load_pipeline(checkpoint_dir: str | os.PathLike, *, device: str | torch.device = "cpu") -> Any:
    """Rebuild a :class:`~graspkit.pipeline.GraspPipeline` from a saved config and load its weights.

    Args:
        checkpoint_dir: a model directory (``<run>/model``), a checkpoint directory, a run's output
            directory (its ``model/``, else its newest checkpoint) or a ``checkpoints`` directory.
        device: where the weights go.
    Returns:
        the pipeline in eval mode, every weight loaded (strict: missing or unexpected keys raise).
    Raises:
        CheckpointError: nothing loadable there, a bad ``config.json``, or weights that do not fit.
        ConfigError: the saved config names components that are not registered now.
    """
    from graspkit.pipeline import GraspPipeline, PipelineConfig

    directory = _model_dir(Path(checkpoint_dir))
    doc = read_config(directory)
    try:
        cfg = PipelineConfig.model_validate(doc["pipeline"])
    except Exception as exc:  # pydantic ValidationError or a registry error
        raise ConfigError(f"{directory / CONFIG_FILE}: the saved pipeline config is not valid now: {exc}") from exc
    pipeline = GraspPipeline.from_config(cfg)
    load_state_dict_strict(pipeline, load_weights(directory / WEIGHTS_FILE), str(directory / WEIGHTS_FILE))
    return pipeline.to(device).eval()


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
        p = self.root / LATEST_FILE
        if not p.is_file():
            return None
        try:
            name = json.loads(p.read_text())["name"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CheckpointError(f"{p}: unreadable ({exc})") from exc
        d = self.root / name
        missing = [f for f in (WEIGHTS_FILE, CONFIG_FILE, STATE_FILE) if not (d / f).is_file()]
        if missing:
            raise CheckpointError(f"{p} names {d}, which lacks {missing}")
        return d

    def save(self, name: str, pipeline: nn.Module, config: Mapping[str, Any], state: Mapping[str, Any]) -> Path:
        """Write checkpoint ``name`` (weights, config, ``state``), then point ``latest.json`` at it."""
        d = self.root / name
        d.mkdir(parents=True, exist_ok=True)
        save_model(d, pipeline, config)
        atomic_write_bytes(d / STATE_FILE, _torch_bytes(dict(state)))
        atomic_write_json(self.root / LATEST_FILE, {"name": name, "position": state.get("position", {})})
        self._prune(keep_name=name)
        return d

    def load_state(self, directory: str | os.PathLike) -> dict[str, Any]:
        """The ``state.pt`` of a checkpoint (``weights_only`` loading: tensors and plain containers)."""
        p = Path(directory) / STATE_FILE
        try:
            return torch.load(p, map_location="cpu", weights_only=True)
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

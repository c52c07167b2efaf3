"""Paths of what ships inside the graspkit package: the sample grasp set, the bundled model
(a small pipeline trained by graspkit on graspkit-generated scenes) and a sample scene.

``"bundled"`` is accepted wherever ``graspkit infer`` / ``graspkit evaluate`` take a checkpoint or
a scene path. How the model was made: ``graspkit/assets/model/README.md``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from graspkit.core.errors import GraspkitError

BUNDLED = "bundled"


def _asset(*parts: str) -> Path:
    return Path(str(resources.files("graspkit").joinpath("assets", *parts)))


def bundled_model_dir() -> Path:
    """The bundled pipeline checkpoint directory (``config.json`` + ``model.safetensors``)."""
    path = _asset("model")
    if not (path / "config.json").is_file():
        raise GraspkitError(f"the bundled model is missing from this installation ({path})")
    return path


def bundled_scene_dir() -> Path:
    """The bundled sample scene (format version 1, one view)."""
    path = _asset("sample_scene", "scene_000000")
    if not (path / "manifest.json").is_file():
        raise GraspkitError(f"the bundled sample scene is missing from this installation ({path})")
    return path


def resolve(value: str | None, kind: str) -> str | None:
    """``"bundled"`` -> the bundled ``kind`` (``"model"`` or ``"scene"``) path; other values unchanged."""
    if value != BUNDLED:
        return value
    return str(bundled_model_dir() if kind == "model" else bundled_scene_dir())

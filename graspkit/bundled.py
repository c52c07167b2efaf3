"""Paths of what ships inside the graspkit package: the sample grasp set, the bundled models
(small pipelines trained by graspkit on graspkit-generated scenes: ``model`` with learned normals,
``model_no_normals`` the same recipe with ``normal_source=none`` for the ablation) and a sample
scene.

``"bundled"`` is accepted wherever ``graspkit infer`` / ``graspkit evaluate`` take a checkpoint or
a scene path (``models.monograsp_no_normals=bundled`` is the no-normals model). How the models
were made: ``graspkit/assets/model/README.md``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from graspkit.core.errors import GraspkitError

BUNDLED = "bundled"


def _asset(*parts: str) -> Path:
    return Path(str(resources.files("graspkit").joinpath("assets", *parts)))


MODELS = ("model", "model_no_normals")
"""Names of the bundled pipeline checkpoints (folders of ``graspkit/assets``)."""


def bundled_model_dir(name: str = "model") -> Path:
    """A bundled pipeline checkpoint directory (``config.json`` + ``weights.safetensors``).

    Args:
        name: ``"model"`` (learned normals) or ``"model_no_normals"`` (``normal_source=none``).
    """
    if name not in MODELS:
        raise GraspkitError(f"no bundled model {name!r}; bundled models are {list(MODELS)}")
    path = _asset(name)
    if not (path / "config.json").is_file():
        raise GraspkitError(f"the bundled model {name!r} is missing from this installation ({path})")
    return path


def bundled_scene_dir() -> Path:
    """The bundled sample scene (format version 1, one view)."""
    path = _asset("sample_scene", "scene_000000")
    if not (path / "manifest.json").is_file():
        raise GraspkitError(f"the bundled sample scene is missing from this installation ({path})")
    return path


def resolve(value: str | None, kind: str) -> str | None:
    """``"bundled"`` -> the bundled ``kind`` (``"scene"`` or a name of :data:`MODELS`) path;
    other values unchanged."""
    if value != BUNDLED:
        return value
    return str(bundled_scene_dir() if kind == "scene" else bundled_model_dir(kind))


CHECKPOINT_NAMES: dict[str, str] = {"bundled": "model", "bundled_no_normals": "model_no_normals"}
"""Names that stand for a bundled model where a checkpoint path is expected (scripts, benchmarks)."""


def resolve_checkpoint(name: str) -> str:
    """``"bundled"`` / ``"bundled_no_normals"`` -> that bundled model's directory; any other value
    (a run or model directory) unchanged."""
    return str(bundled_model_dir(CHECKPOINT_NAMES[name])) if name in CHECKPOINT_NAMES else name

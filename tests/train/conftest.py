"""Fixtures of the training tests: a tiny generated dataset (once per session) and a tiny config."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import torch

TINY_BACKBONE = "tiny_test"
"""A backbone registered by these tests only (timm's ``test_resnet``, 0.4 M parameters)."""

TINY_DETECTOR = ("detector.options.backbone=test_resnet", "detector.options.neck_channels=16",
                 "detector.options.head_channels=16")  # fmt: skip
TINY_NORMALS = ("normal_source.options.backbone=test_resnet",)
TINY_MODELS: tuple[str, ...] = (
    # light enough for a shared 2-core CPU: timm's test network everywhere, 32 px crops
    f"backbone={TINY_BACKBONE}",
    "head.options.hidden_dim=32",
    "crop.size=32",
    "crop.radius=8",
)

TINY_DENSE_MODELS: tuple[str, ...] = (
    f"backbone={TINY_BACKBONE}",
    "head.options.neck_channels=8",
    "head.options.head_channels=8",
)
"""The tiny models with ``head=dense`` (no crops; its own neck and branch widths)."""


class _TinyBackbonePlugin:
    """An in-process plugin, registered the way a third party's would be (no installation)."""

    from graspkit import hookimpl

    @hookimpl
    def graspkit_backbones(self):
        from functools import partial

        from graspkit.components.backbones import create_timm_backbone

        return {TINY_BACKBONE: partial(create_timm_backbone, "test_resnet")}


@pytest.fixture(scope="session", autouse=True)
def tiny_backbone():
    """Register :data:`TINY_BACKBONE` for the whole session (subprocess tests use registered ones)."""
    from graspkit.registry import get_registry

    with get_registry().plugin(_TinyBackbonePlugin(), "graspkit-tests-tiny-backbone") as name:
        yield name


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory) -> Path:
    """2 clutter scenes x 2 views of 96x64 px (about 10 s). The folder name is shared with
    tests/eval's fixture: generation is resumable, so a session running both generates it once."""
    from graspkit.data.generate import GenerateConfig, generate_dataset

    root = tmp_path_factory.getbasetemp() / "graspkit_tiny_scenes"
    generate_dataset(
        GenerateConfig(
            output_dir=str(root), n_scenes=2, views=2, camera={"width": 96, "height": 64}, render={"spp": 2},
            grasps={"n_samples": 80}, layout="clutter", clutter_objects=(4, 4), progress=False,
        )
    )  # fmt: skip
    return root


@pytest.fixture(scope="session")
def tiny_overrides(tiny_root) -> Callable[..., list[str]]:
    """``tiny_overrides(output_dir, *extra)``: overrides of a 1-epoch run of every stage on the tiny set
    (train and held-out root are the same folder: these tests check mechanics, not generalisation)."""

    def make(output_dir: Path | str | None, *extra: str) -> list[str]:
        choice = {e.split("=")[0]: e.split("=", 1)[1] for e in extra
                  if e.startswith(("detector=", "normal_source=", "head="))}  # fmt: skip
        models = TINY_MODELS if choice.get("head", "dwa") == "dwa" else TINY_DENSE_MODELS
        base = [
            f"data.train={tiny_root}",
            f"data.test={tiny_root}",
            *models,
            *(TINY_DETECTOR if choice.get("detector", "heatmap") == "heatmap" else ()),
            *(TINY_NORMALS if choice.get("normal_source", "learned") == "learned" else ()),
            "train.detector.epochs=1",
            "train.normals.epochs=1",
            "train.dwa.epochs=1",
            "train.dwa.batch_size=16",
            "train.dwa.images_per_batch=2",
            "progress=false",
        ]
        if output_dir is not None:
            base.append(f"output_dir={output_dir}")
        return [*base, *extra]

    return make


@pytest.fixture(scope="session")
def tiny_config(tiny_overrides) -> Callable[..., object]:
    """``tiny_config(output_dir, *extra)``: the validated :class:`TrainConfig` of :func:`tiny_overrides`."""
    from graspkit.config import compose_config, validate_config
    from graspkit.train.config import TrainConfig

    def make(output_dir: Path | str | None, *extra: str):
        return validate_config(TrainConfig, compose_config("train", tiny_overrides(output_dir, *extra)))

    return make


@pytest.fixture(scope="session", autouse=True)
def _one_thread():
    """The CPU is shared: one torch thread in these tests (also keeps CPU results bit-reproducible)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)

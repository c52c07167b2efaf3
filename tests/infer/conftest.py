"""Shared fixtures of the inference-output tests: one small generated scene (session scope) and
an oracle pipeline (GT keypoints and normals, untrained DWA head: fine for geometry and IO)."""

from __future__ import annotations

from pathlib import Path

import pytest

from graspkit.pipeline.pipeline import GraspPipeline, PipelineConfig

SMALL_CROP = {"radius": 12, "size": 32}


def pipeline_config(**slots) -> PipelineConfig:
    base = {
        "representation": {"name": "monograsp"},
        "detector": {"name": "oracle"},
        "normal_source": {"name": "oracle"},
        "head": {"name": "dwa"},
        "backbone": {"name": "resnet18"},
        "crop": SMALL_CROP,
    }
    return PipelineConfig(**{**base, **slots})


@pytest.fixture(scope="session")
def scene_dir(tmp_path_factory) -> Path:
    """A generated 96x64 clutter scene with one view and valid keypoints (seed 2: 41 of them)."""
    from graspkit.data.generate import GenerateConfig, generate_dataset

    root = tmp_path_factory.mktemp("infer_data")
    cfg = GenerateConfig(
        output_dir=str(root),
        seed=2,
        n_scenes=1,
        views=1,
        camera={"width": 96, "height": 64},
        render={"spp": 2},
        grasps={"n_samples": 80},
        progress=False,
    )
    generate_dataset(cfg)
    (scene,) = sorted(root.glob("scene_*"))
    return scene


@pytest.fixture(scope="session")
def oracle_config() -> PipelineConfig:
    """Oracle detector and normals, an untrained DWA head on ResNet-18 over 32x32 crops."""
    return pipeline_config()


@pytest.fixture(scope="session")
def oracle_pipeline(oracle_config) -> GraspPipeline:
    import torch

    torch.manual_seed(0)
    return GraspPipeline.from_config(oracle_config)

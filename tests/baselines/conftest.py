"""Shared fixtures of the baseline tests: a tiny generated dataset and analytic box scenes."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics

SMALL_BOX = ((-0.02, -0.05, 0.0), (0.02, 0.05, 0.05))
"""A 4 x 10 x 5 cm box on the table (base frame): graspable only across its 4 cm width."""


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """One intra-op thread for these modules: on a shared 2-core machine, two threads contend and a
    training step gets several times slower; restored afterwards."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory) -> str:
    """Two single-object scenes, one view each, 128x96 (about 5 s). With the generator's seed 2
    these are a flat box (too wide to grasp) and a transparent tumbler (graspable from GT depth;
    seed 0's bottle of the current families gives the depth detector no pair at this resolution);
    tests that need a material look it up in the manifests rather than relying on that."""
    from graspkit.data.generate import GenerateConfig, generate_dataset

    root = tmp_path_factory.mktemp("baseline_scenes")
    generate_dataset(
        GenerateConfig(
            output_dir=str(root),
            n_scenes=2,
            views=1,
            layout="single",
            camera={"width": 128, "height": 96},
            render={"spp": 2},
            grasps={"n_samples": 80},
            progress=False,
            seed=2,
        )
    )
    return str(root)


@pytest.fixture(scope="session")
def box_camera() -> tuple[CameraIntrinsics, np.ndarray]:
    """A 240x180 camera 0.5 m from a box scene, 37 degrees above the table (about 2 mm per pixel)."""
    return CameraIntrinsics.from_fov(240, 180, 45.0), se3.look_at((0.0, -0.3, 0.4), (0.0, 0.0, 0.03))

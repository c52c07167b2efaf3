"""A tiny generated dataset shared by the evaluation tests (about 10 s, once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory) -> Path:
    """2 clutter scenes x 2 views of 96x64 px. The folder name is shared with tests/train's fixture:
    generation is resumable, so a session running both suites generates it once."""
    from graspkit.data.generate import GenerateConfig, generate_dataset

    root = tmp_path_factory.getbasetemp() / "graspkit_tiny_scenes"
    generate_dataset(
        GenerateConfig(
            out_dir=str(root), n_scenes=2, views=2, camera={"width": 96, "height": 64}, render={"spp": 2},
            grasps={"n_samples": 80}, layout="clutter", clutter_objects=(4, 4), progress=False,
        )
    )  # fmt: skip
    return root


@pytest.fixture(autouse=True)
def _one_thread():
    """The CPU is shared: keep torch to one thread in these tests."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)

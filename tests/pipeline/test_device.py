"""One device rule for training and inference (graspkit.pipeline.device)."""

from __future__ import annotations

import pytest
import torch

from graspkit.core.errors import ConfigError
from graspkit.pipeline.device import resolve_device


def test_device_strings():
    assert resolve_device("cpu") == torch.device("cpu")
    want_auto = torch.device("cuda:2") if torch.cuda.is_available() else torch.device("cpu")
    assert resolve_device("auto", local_rank=2) == want_auto
    # a bare "cuda" is the process's local GPU; an explicit index is kept
    assert resolve_device("cuda", local_rank=3, check_available=False) == torch.device("cuda:3")
    assert resolve_device("cuda:1", local_rank=3, check_available=False) == torch.device("cuda:1")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_without_cuda_is_refused():
    with pytest.raises(ConfigError, match=r"device: 'cuda' requested but CUDA is not available"):
        resolve_device("cuda")


@pytest.mark.parametrize("bad", ["gpu0", "cuda:x", 5, None])
def test_bad_device_names_the_argument(bad):
    with pytest.raises(ConfigError, match=r"^device: "):
        resolve_device(bad)

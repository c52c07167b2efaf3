"""Shared fixtures for the math-core tests: one ``backend`` fixture that runs a test on
numpy and torch, in float32 and float64 (kornia's dtype/device axis)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
import torch

from graspkit.core.arrays import is_torch, to_numpy


@dataclass(frozen=True)
class Backend:
    """Converts float64 numpy reference data into one array backend and dtype, and checks
    that results come back in that backend and dtype."""

    name: str
    dtype: Any

    @property
    def is_float64(self) -> bool:
        return self.dtype in (np.float64, torch.float64)

    @property
    def atol(self) -> float:
        """Absolute tolerance for O(1) quantities computed in this dtype."""
        return 1e-12 if self.is_float64 else 2e-6

    @property
    def rtol(self) -> float:
        return 1e-12 if self.is_float64 else 2e-6

    def __call__(self, x: Any) -> Any:
        x = np.asarray(x, dtype=np.float64)
        if self.name == "torch":
            return torch.as_tensor(x, dtype=self.dtype)
        return x.astype(self.dtype)

    def assert_native(self, y: Any) -> None:
        """``y`` is an array of this backend and dtype."""
        if self.name == "torch":
            assert is_torch(y), type(y)
            assert y.dtype == self.dtype, y.dtype
        else:
            assert isinstance(y, np.ndarray), type(y)
            assert y.dtype == self.dtype, y.dtype

    def assert_close(self, actual: Any, expected: Any, scale: float = 1.0) -> None:
        """Compare in float64 with this dtype's tolerance (``scale`` widens it)."""
        np.testing.assert_allclose(
            to_numpy(actual).astype(np.float64),
            np.asarray(to_numpy(expected), dtype=np.float64),
            rtol=self.rtol * scale,
            atol=self.atol * scale,
        )


_BACKENDS = [
    Backend("numpy", np.float32),
    Backend("numpy", np.float64),
    Backend("torch", torch.float32),
    Backend("torch", torch.float64),
]


@pytest.fixture(params=_BACKENDS, ids=lambda b: f"{b.name}-{str(b.dtype).split('.')[-1].rstrip(chr(39) + '>')}")
def backend(request) -> Backend:
    return request.param

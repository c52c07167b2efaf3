"""Shared helpers: as_generator (one seed rule) and smoothstep (one ramp)."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.core.arrays import smoothstep
from graspkit.core.checks import as_generator
from graspkit.core.errors import InputTypeError, ParameterError


def test_smoothstep_hand_values_and_clipping():
    np.testing.assert_allclose(smoothstep(np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0])),
                               [0.0, 0.0, 0.15625, 0.5, 1.0, 1.0])  # fmt: skip
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(smoothstep(x) + smoothstep(1 - x), 1.0, atol=1e-15)  # symmetric ramp


def test_as_generator():
    g = np.random.default_rng(3)
    assert as_generator(g) is g
    assert as_generator(np.int64(7)).integers(1 << 30) == np.random.default_rng(7).integers(1 << 30)
    for bad in (True, 1.5, "3", None):
        with pytest.raises(InputTypeError, match=r"^rng: expected a numpy.random.Generator"):
            as_generator(bad, "rng")

    class MyError(ParameterError):
        pass

    with pytest.raises(MyError, match="seed"):
        as_generator("x", "seed", MyError)

"""graspkit.core.fused: blocked, whole and autograd evaluation of a kernel give the same arrays,
laid out as the Out specs say (pose columns, constant bottom row, contacts, scalars)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspkit.core import fused
from graspkit.core.fused import CONTACTS, POSE, SCALAR, Out, columns, evaluate, vector


def toy_kernel(o, c, a, b):
    """Pose with x = (a, b, c0), y = (cos a, sin b, 1), z = (a b, a + b, a - b), t = (1, 2, 3) * c1;
    contacts (a, b, 0) and (0, a, b); scalar sqrt(a^2 + b^2)."""
    return (
        a, b, a * 0.0 + c[0], o.cos(a), o.sin(b), a * 0.0 + 1.0, a * b, a + b, a - b,
        a * 0.0 + c[1], a * 0.0 + 2.0 * c[1], a * 0.0 + 3.0 * c[1],
        a, b, a * 0.0, a * 0.0, a, b,
        o.sqrt(a * a + b * b),
    )  # fmt: skip


def expected(a, b, c):
    n = a.shape[0]
    P = np.zeros((n, 4, 4))
    P[:, :3, 0] = np.stack([a, b, np.full(n, c[0])], -1)
    P[:, :3, 1] = np.stack([np.cos(a), np.sin(b), np.ones(n)], -1)
    P[:, :3, 2] = np.stack([a * b, a + b, a - b], -1)
    P[:, :3, 3] = np.array([1.0, 2.0, 3.0]) * c[1]
    P[:, 3, 3] = 1.0
    C = np.stack([np.stack([a, b, 0 * a], -1), np.stack([0 * a, a, b], -1)], 1)
    return P, C, np.hypot(a, b)


@pytest.mark.parametrize("n", [1, 4, 5, 13])
def test_blocked_numpy_layout_matches_hand_built_arrays(monkeypatch, n):
    monkeypatch.setattr(fused, "BLOCK", 4)  # 13 rows = three full blocks and a partial one
    rng = np.random.default_rng(n)
    ab = rng.normal(size=(n, 2))
    c = (0.5, -2.0)
    P, C, S = evaluate(toy_kernel, c, columns(ab), (POSE, CONTACTS, SCALAR))
    eP, eC, eS = expected(ab[:, 0], ab[:, 1], c)
    np.testing.assert_array_equal(P, eP)
    np.testing.assert_array_equal(C, eC)
    np.testing.assert_allclose(S, eS, rtol=1e-15)


def test_torch_blocked_whole_and_autograd_agree(monkeypatch):
    monkeypatch.setattr(fused, "TORCH_BLOCK", 3)
    ab = torch.tensor(np.random.default_rng(1).normal(size=(10, 2)))
    c = (0.5, -2.0)
    blocked = evaluate(toy_kernel, c, columns(ab), (POSE, CONTACTS, SCALAR))
    leaf = ab.clone().requires_grad_(True)
    whole = evaluate(toy_kernel, c, columns(leaf), (POSE, CONTACTS, SCALAR))
    assert whole[0].requires_grad
    for x, y in zip(blocked, whole, strict=True):
        torch.testing.assert_close(x, y.detach(), rtol=0, atol=1e-15)
    # d sqrt(a^2 + b^2) / d(a, b) = (a, b) / sqrt(a^2 + b^2)
    whole[2].sum().backward()
    torch.testing.assert_close(leaf.grad, ab / torch.linalg.vector_norm(ab, dim=1, keepdim=True))


def test_extra_kernel_results_are_ignored_and_vector_outputs():
    ab = np.arange(6.0).reshape(3, 2)
    (v,) = evaluate(lambda o, c, a, b: (a, b, a + b, a * b), (), columns(ab), (vector(2),))
    np.testing.assert_array_equal(v, ab)
    (s,) = evaluate(lambda o, c, a, b: (a + b, a * b), (), columns(ab), (Out((), ((),)),))
    np.testing.assert_array_equal(s, ab.sum(1))


def test_outputs_are_fresh_arrays():
    ab = np.ones((4, 2))
    (v,) = evaluate(lambda o, c, a, b: (a, b), (), columns(ab), (vector(2),))
    v[:] = 7.0
    assert np.all(ab == 1.0)

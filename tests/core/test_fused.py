"""graspkit.core.fused: blocked, whole and autograd evaluation of a kernel give the same arrays,
laid out as the Out specs say (pose columns, constant bottom row, contacts, scalars)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core import fused
from graspkit.core.errors import InputTypeError, ShapeError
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


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 40), block=st.integers(1, 16), torch_backend=st.booleans(), seed=st.integers(0, 2**31))
def test_out_buffers_equal_fresh_outputs(n, block, torch_backend, seed):
    """Writing into caller buffers (``out=``) gives exactly the fresh arrays, for any block size."""
    ab = np.random.default_rng(seed).normal(size=(n, 2))
    if torch_backend:
        ab = torch.as_tensor(ab)
    c = (0.5, -2.0)
    outs = (POSE, CONTACTS, SCALAR)
    fresh = evaluate(toy_kernel, c, columns(ab), outs, block=block)
    empty = (lambda s: torch.empty(s, dtype=torch.float64)) if torch_backend else np.empty
    buffers = [empty((n, 4, 4)), None, empty((n,))]
    got = evaluate(toy_kernel, c, columns(ab), outs, block=block, out=buffers)
    assert got[0] is buffers[0] and got[2] is buffers[2]
    for x, y in zip(got, fresh, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_out_buffers_under_autograd_hold_the_differentiable_result():
    leaf = torch.tensor(np.random.default_rng(2).normal(size=(6, 2)), requires_grad=True)
    buf = torch.empty(6, dtype=torch.float64)
    _, _, s = evaluate(toy_kernel, (0.5, -2.0), columns(leaf), (POSE, CONTACTS, SCALAR), out=[None, None, buf])
    assert s is buf and s.requires_grad
    s.sum().backward()
    torch.testing.assert_close(leaf.grad, leaf.detach() / torch.linalg.vector_norm(leaf.detach(), dim=1, keepdim=True))


def test_fresh_torch_cpu_outputs_are_ordinary_tensors():
    """Fresh torch CPU outputs come from numpy's allocator (huge pages) but behave as tensors."""
    ab = torch.tensor(np.random.default_rng(3).normal(size=(5, 2)))
    P, C = evaluate(toy_kernel, (0.5, -2.0), columns(ab), (POSE, CONTACTS))
    assert isinstance(P, torch.Tensor) and P.dtype == torch.float64 and P.is_contiguous()
    eP, eC, _ = expected(ab[:, 0].numpy(), ab[:, 1].numpy(), (0.5, -2.0))
    np.testing.assert_allclose(P.numpy(), eP, rtol=0, atol=1e-15)  # torch's sin and cos, not numpy's
    np.testing.assert_array_equal(C.numpy(), eC)
    torch.testing.assert_close(P @ P, torch.as_tensor(eP @ eP))
    f32 = evaluate(toy_kernel, (0.5, -2.0), columns(ab.float()), (POSE,))[0]
    assert f32.dtype == torch.float32


def test_check_out_refuses_bad_buffers_with_typed_errors():
    like = np.zeros((3, 2))
    assert fused.check_out(np.empty((3, 4, 4)), (3, 4, 4), like, "x") is not None
    with pytest.raises(ShapeError, match=r"x: expected shape \(3, 4, 4\), got \(4, 4, 4\)"):
        fused.check_out(np.empty((4, 4, 4)), (3, 4, 4), like, "x")
    with pytest.raises(InputTypeError, match="dtype float64"):
        fused.check_out(np.empty((3, 4, 4), np.float32), (3, 4, 4), like, "x")
    with pytest.raises(InputTypeError, match="a numpy array"):
        fused.check_out(torch.empty((3, 4, 4), dtype=torch.float64), (3, 4, 4), like, "x")
    with pytest.raises(InputTypeError, match="a numpy array"):
        fused.check_out([[0.0]], (3, 4, 4), like, "x")
    ro = np.empty((3, 4, 4))
    ro.flags.writeable = False
    with pytest.raises(InputTypeError, match="read-only"):
        fused.check_out(ro, (3, 4, 4), like, "x")
    tlike = torch.zeros((3, 2), dtype=torch.float64)
    with pytest.raises(InputTypeError, match="a torch tensor"):
        fused.check_out(np.empty((3, 4, 4)), (3, 4, 4), tlike, "x")
    with pytest.raises(InputTypeError, match="require grad"):
        fused.check_out(torch.empty((3, 4, 4), dtype=torch.float64, requires_grad=True), (3, 4, 4), tlike, "x")
    with pytest.raises(InputTypeError, match="expected a tuple of 2"):
        fused.check_outs(np.empty((3, 4, 4)), ("poses", "contacts"), ((3, 4, 4), (3, 2, 3)), like, "who")
    with pytest.raises(InputTypeError, match="exactly the fields"):
        fused.check_out_fields({"a": np.empty(3)}, {"a": (3,), "b": (3,)}, like, "who")


@pytest.mark.slow
def test_compiled_blocks_write_in_place(monkeypatch):
    """The compiled kernel on CPU without autograd writes blocks into the outputs (here four
    blocks and a partial one, into a caller's buffer): the eager results to rounding."""
    monkeypatch.setattr(fused, "COMPILED_BLOCK", 4)
    ab = torch.tensor(np.random.default_rng(4).normal(size=(18, 2)))
    outs = (POSE, CONTACTS, SCALAR)
    compiled = fused.compiled_whole(toy_kernel, outs)
    buf = torch.empty((18, 4, 4), dtype=torch.float64)
    got = evaluate(toy_kernel, (0.5, -2.0), columns(ab), outs, compiled=compiled, out=[buf, None, None])
    want = evaluate(toy_kernel, (0.5, -2.0), columns(ab), outs)
    assert got[0] is buf
    for x, y in zip(got, want, strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=1e-12)

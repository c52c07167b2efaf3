"""graspkit.core.numba_kernels: the numba loop of every codec's encode and decode kernel equals
the blocked numpy evaluation (the path the per-grasp reference loops check), with and without
``out=`` buffers, validated and trusted; bad inputs raise the same typed errors with the same
messages; without numba everything stays on numpy."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import graspkit
from graspkit.core import fused, numba_kernels
from graspkit.core.errors import MissingDependencyError
from graspkit.testing import random_tabletop_grasps, tabletop_context

pytestmark = pytest.mark.skipif(not numba_kernels.available(), reason="numba not installed (the fast extra)")

CODECS = ("monograsp", "contact_graspnet", "l2g")
CTX = tabletop_context()
RTOL, ATOL = 1e-12, 1e-14
"""numba runs the same IEEE operations in the same order (``fastmath=False``); only ``cos, sin``
(fdlibm's, in numba_kernels) and ``atan2`` may differ from numpy's, by an ulp."""
B = numba_kernels.BLOCK


def _on(backend: str, fn, *args, **kwargs):
    with fused.kernel_backend(backend):
        return fn(*args, **kwargs)


def _outcome(backend: str, fn, *args, **kwargs):
    """``("ok", result)`` or ``("raised", type, message)`` of ``fn`` under ``backend``."""
    try:
        return ("ok", _on(backend, fn, *args, **kwargs))
    except Exception as exc:  # compared between backends, type and message
        return ("raised", type(exc), str(exc))


def _assert_fields_close(a, b) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        np.testing.assert_allclose(b[k], a[k], rtol=RTOL, atol=ATOL, err_msg=k)


def _assert_grasps_close(a, b) -> None:
    np.testing.assert_allclose(b.poses, a.poses, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(b.contacts, a.contacts, rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(b.widths, a.widths)


def _field_buffers(fields):
    return {k: np.full_like(v, np.nan) for k, v in fields.items()}


def _pose_buffers(n: int):
    return (np.full((n, 4, 4), np.nan), np.full((n, 2, 3), np.nan))


@pytest.mark.parametrize("name", CODECS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), frame=st.sampled_from(["base", "camera"]))
def test_numba_equals_numpy(name, seed, n, frame):
    rep = graspkit.get_representation(name)
    g = random_tabletop_grasps(n, np.random.default_rng(seed), CTX, frame=frame)
    for validate in (True, False):
        f_np = _on("numpy", rep.encode, g, CTX, validate=validate)
        _assert_fields_close(f_np, _on("numba", rep.encode, g, CTX, validate=validate))
        buffers = _field_buffers(f_np)
        f_out = _on("numba", rep.encode, g, CTX, validate=validate, out=buffers)
        assert all(f_out[k] is buffers[k] for k in buffers)
        _assert_fields_close(f_np, f_out)

        d_np = _on("numpy", rep.decode, f_np, CTX, validate=validate)
        _assert_grasps_close(d_np, _on("numba", rep.decode, f_np, CTX, validate=validate))
        poses, contacts = _pose_buffers(n)
        d_out = _on("numba", rep.decode, f_np, CTX, validate=validate, out=(poses, contacts))
        assert d_out.poses is poses and d_out.contacts is contacts
        _assert_grasps_close(d_np, d_out)


@pytest.mark.parametrize("name", CODECS)
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), data=st.data())
def test_numba_equals_numpy_on_perturbed_fields(name, seed, data):
    """Fields off the encoder's image (any angle, noisy directions, strided columns): the
    clamp rules and norms of the kernels agree too."""
    rep = graspkit.get_representation(name)
    n = 16
    fields = rep.encode(random_tabletop_grasps(n, np.random.default_rng(seed), CTX), CTX)
    rng = np.random.default_rng(seed + 1)
    noise = data.draw(st.floats(0.0, 1e-4))
    for k, v in fields.items():
        if k == "phi":
            fields[k] = rng.uniform(-0.5, np.pi + 0.5, n)
        elif v.ndim == 2:  # a strided copy: the kernels read every column of any layout
            wide = np.zeros((n, 2 * v.shape[1]))
            wide[:, ::2] = v + noise * rng.standard_normal(v.shape)
            fields[k] = wide[:, ::2]
    for validate in (True, False):
        a = _outcome("numpy", rep.decode, fields, CTX, validate=validate)
        b = _outcome("numba", rep.decode, fields, CTX, validate=validate)
        assert a[0] == b[0], (a, b)
        if a[0] == "ok":
            _assert_grasps_close(a[1], b[1])
        else:
            assert a[1:] == b[1:]


def _corruptions(name: str, fields):
    """``(label, fields)`` pairs that the validated decoder refuses."""
    out = []
    for k in fields:
        bad = {q: w.copy() for q, w in fields.items()}
        bad[k].reshape(-1)[3] = np.nan
        out.append((f"nan in {k}", bad))
    unit = {"monograsp": ["n_x"], "contact_graspnet": ["n_x", "n_z"], "l2g": []}[name]
    for k in unit:
        bad = {q: w.copy() for q, w in fields.items()}
        bad[k][5] *= 1.5
        out.append((f"{k} not unit", bad))
    if "w" in fields:
        bad = {q: w.copy() for q, w in fields.items()}
        bad["w"][2] = -0.01
        out.append(("negative width", bad))
    if name == "l2g":
        bad = {q: w.copy() for q, w in fields.items()}
        bad["P2"][4] = bad["P1"][4]
        out.append(("zero width", bad))
    if name == "monograsp":
        bad = {q: w.copy() for q, w in fields.items()}
        bad["d"][1] = -0.5
        out.append(("behind the camera", bad))
    return out


@pytest.mark.parametrize("name", CODECS)
@pytest.mark.parametrize("policy", ["clamp", "raise"])
def test_bad_fields_raise_the_same_errors(name, policy):
    rep = graspkit.get_representation(name)
    ctx = replace(CTX, angle_policy=policy)
    fields = rep.encode(random_tabletop_grasps(12, np.random.default_rng(3), ctx), ctx)
    if policy == "raise" and "phi" in fields:
        fields["phi"][7] = np.pi + 0.5
    raised = 0
    for label, bad in [("infeasible phi" if policy == "raise" else "as encoded", fields), *_corruptions(name, fields)]:
        a, b = _outcome("numpy", rep.decode, bad, ctx), _outcome("numba", rep.decode, bad, ctx)
        assert a[0] == b[0], label
        if a[0] == "raised":
            raised += 1
            assert a[1:] == b[1:], label
    assert raised >= 2


@pytest.mark.parametrize("name", CODECS)
def test_unrepresentable_grasps_raise_the_same_errors(name):
    rep = graspkit.get_representation(name)
    g = random_tabletop_grasps(10, np.random.default_rng(4), CTX)
    poses = g.poses.copy()
    poses[6, :3, :3] = poses[6, :3, :3] @ np.diag([1.0, -1.0, -1.0])  # approach turned upwards
    g = replace(g, poses=poses, contacts=None)
    a, b = _outcome("numpy", rep.encode, g, CTX), _outcome("numba", rep.encode, g, CTX)
    assert a[0] == b[0]
    if a[0] == "raised":
        assert a[1:] == b[1:]
    else:
        _assert_fields_close(a[1], b[1])


def test_auto_uses_numba_for_large_float64_batches_only(monkeypatch):
    calls = []
    real = numba_kernels.driver
    monkeypatch.setattr(numba_kernels, "driver", lambda *a: calls.append(a) or real(*a))
    rep = graspkit.get_representation("contact_graspnet")
    g = random_tabletop_grasps(fused.NUMBA_MIN_ROWS, np.random.default_rng(0), CTX)
    with fused.kernel_backend("auto"):
        rep.encode(random_tabletop_grasps(8, np.random.default_rng(1), CTX), CTX)
        assert not calls
        f = rep.encode(g, CTX)
        assert calls
        calls.clear()
        rep.decode({k: v.astype(np.float32) for k, v in f.items()}, CTX)  # float32 stays numpy
        assert not calls


def test_kernel_backend_without_numba(monkeypatch):
    monkeypatch.setattr(numba_kernels, "numba", None)
    with pytest.raises(MissingDependencyError, match="graspkit\\[fast\\]"), fused.kernel_backend("numba"):
        pass
    rep = graspkit.get_representation("monograsp")
    g = random_tabletop_grasps(fused.NUMBA_MIN_ROWS, np.random.default_rng(0), CTX)
    with fused.kernel_backend("auto"):  # numpy, silently
        rep.decode(rep.encode(g, CTX), CTX)


def test_unknown_kernel_backend():
    with pytest.raises(ValueError, match="expected one of"), fused.kernel_backend("fortran"):
        pass


def test_loops_live_in_the_cache_dir():
    rep = graspkit.get_representation("l2g")
    g = random_tabletop_grasps(4, np.random.default_rng(0), CTX)
    _on("numba", rep.encode, g, CTX)
    files = list(numba_kernels.cache_dir().glob("loop_graspkit_l2g_codec__encode_kernel_*.py"))
    assert files and "do not edit" in files[0].read_text()


@pytest.mark.parametrize("name", CODECS)
def test_validated_decode_fuses_its_checks(monkeypatch, name):
    """Valid fields: the validated numba decode returns from the fused loop (the codec's checked
    evaluation never runs); a flagged grasp falls back to it and raises its error."""
    import importlib

    rep = graspkit.get_representation(name)
    codec = importlib.import_module(type(rep).__module__)
    calls = []
    real = codec.evaluate
    monkeypatch.setattr(codec, "evaluate", lambda *a, **kw: calls.append(a[0]) or real(*a, **kw))
    fields = rep.encode(random_tabletop_grasps(9, np.random.default_rng(8), CTX), CTX)
    calls.clear()
    back = _on("numba", rep.decode, fields, CTX)
    assert not calls
    _assert_grasps_close(_on("numpy", rep.decode, fields, CTX), back)
    bad = {k: v.copy() for k, v in fields.items()}
    if name == "l2g":
        bad["P2"][4] = bad["P1"][4]
    else:
        bad["w"][4] = -0.01
    a, b = _outcome("numpy", rep.decode, bad, CTX), _outcome("numba", rep.decode, bad, CTX)
    assert a[0] == b[0] == "raised" and a[1:] == b[1:]
    assert codec._decode_kernel in calls


@pytest.mark.parametrize("name", CODECS)
@pytest.mark.parametrize("n", [B - 1, B, B + 1, 2 * B + 7])
def test_block_boundaries(name, n):
    """The generated loop works in blocks of ``BLOCK`` grasps (gather, kernel, scatter): every
    grasp of a partial last block is written, and a bad grasp in a later block is still found."""
    rep = graspkit.get_representation(name)
    g = random_tabletop_grasps(n, np.random.default_rng(n), CTX)
    f_np = _on("numpy", rep.encode, g, CTX)
    _assert_fields_close(f_np, _on("numba", rep.encode, g, CTX))
    poses, contacts = _pose_buffers(n)
    d_nb = _on("numba", rep.decode, f_np, CTX, out=(poses, contacts))
    _assert_grasps_close(_on("numpy", rep.decode, f_np, CTX), d_nb)
    assert np.isfinite(poses).all() and np.isfinite(contacts).all()
    bad = {k: v.copy() for k, v in f_np.items()}
    first = next(iter(bad))
    bad[first].reshape(n, -1)[n - 1, 0] = np.nan  # the last grasp: in the last (partial) block
    a, b = _outcome("numpy", rep.decode, bad, CTX), _outcome("numba", rep.decode, bad, CTX)
    assert a[0] == b[0] == "raised" and a[1:] == b[1:]


def _compiled_trig():
    import numba

    @numba.njit
    def both(x):
        c, s = np.empty_like(x), np.empty_like(x)
        for i in range(x.shape[0]):
            c[i], s[i] = numba_kernels.OPS.cos(x[i]), numba_kernels.OPS.sin(x[i])
        return c, s

    return both


TRIG = None


def _trig(x: np.ndarray):
    global TRIG
    TRIG = TRIG or _compiled_trig()
    return TRIG(np.asarray(x, dtype=np.float64))


def test_fast_cos_sin_against_libm():
    """The loops' cos and sin (fdlibm's reduction and polynomials, numba_kernels.fast_cos/_sin)
    are within 1 ulp of numpy's (libm's) on [-10, 10], [0, pi], near multiples of pi/2 (where
    the reduction cancels) and up to 2^19 pi/2; NaN beyond that range, for inf and for NaN."""
    rng = np.random.default_rng(0)
    k = np.arange(-64, 65) * (np.pi / 2)
    near = [k, np.nextafter(k, np.inf), np.nextafter(k, -np.inf)]
    wide = rng.uniform(-8.2e5, 8.2e5, 20000)
    special = [0.0, -0.0, 5e-324, 1e-300, np.pi, -np.pi]
    x = np.concatenate([rng.uniform(-10, 10, 20000), rng.uniform(0, np.pi, 20000), *near, wide, special])
    c, s = _trig(x)
    for got, ref in ((c, np.cos(x)), (s, np.sin(x))):
        ulp = np.abs(got - ref) / np.spacing(np.maximum(np.abs(got), np.abs(ref)))  # ulps of the wider
        assert ulp.max() <= 1.0
        assert np.mean(got == ref) > 0.8
    # the pure-Python definitions are the same functions
    for v in (0.3, 2.0, -7.5, 1e5):
        assert numba_kernels.fast_cos(v) == pytest.approx(np.cos(v), rel=0, abs=2.3e-16)
        assert numba_kernels.fast_sin(v) == pytest.approx(np.sin(v), rel=0, abs=2.3e-16)
    c, s = _trig([1e6, -1e6, np.inf, -np.inf, np.nan])
    assert np.isnan(c).all() and np.isnan(s).all()
    # hand-worked: exact values of the kernels' fixed points
    c, s = _trig([0.0, -0.0])
    assert c.tolist() == [1.0, 1.0] and s[0] == 0.0 and np.signbit(s[1])


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-8.2e5, 8.2e5, allow_nan=False))
def test_fast_cos_sin_property(x):
    c, s = _trig([x])
    for got, ref in ((c[0], np.cos(x)), (s[0], np.sin(x))):
        assert abs(got - ref) <= np.spacing(max(abs(got), abs(ref)))  # 1 ulp (of the wider binade)

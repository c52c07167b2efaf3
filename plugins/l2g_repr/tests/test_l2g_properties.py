"""L2G codec: property tests (round trips, vectorised vs reference, gradients)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit import grasp_pose_errors
from graspkit.core.arrays import to_numpy
from graspkit.testing import random_tabletop_grasps, tabletop_context, tabletop_grasp_sets
from graspkit_l2g import L2GRepresentation
from graspkit_l2g.reference import decode_reference, encode_reference

REP = L2GRepresentation()
CTX = tabletop_context()
SETTINGS = settings(max_examples=30, deadline=None)

# atol per (backend, dtype) for "exactly the same grasp" after a round trip
ATOL = {np.float64: 1e-10, np.float32: 2e-5, torch.float64: 1e-10, torch.float32: 2e-5}


def as_dtype(grasps, dtype):
    if isinstance(dtype, torch.dtype):
        return grasps.torch(dtype=dtype)
    # GraspSet casts widths/contacts/scores to the poses' dtype
    return replace(grasps, poses=grasps.poses.astype(dtype))


def random_fields(seed: int, n: int, ctx=CTX) -> dict[str, np.ndarray]:
    """L2G fields drawn straight in field space: P1 in a box, contact axis at least 0.1 rad off the
    platform normal, width in [0.1, 0.95] * max_width, phi uniform in [0, pi] plus the end points."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    keep = np.abs(d[:, 2]) < math.cos(0.1)
    d[~keep] = (1.0, 0.0, 0.0)
    P1 = rng.uniform(-0.15, 0.15, size=(n, 3))
    P2 = P1 + rng.uniform(0.1, 0.95, size=(n, 1)) * ctx.gripper.max_width * d
    phi = rng.uniform(0.0, math.pi, size=n)
    phi[rng.uniform(size=n) < 0.15] = 0.0
    phi[rng.uniform(size=n) < 0.15] = math.pi
    return {"P1": P1, "P2": P2, "phi": phi}


def assert_same_grasps(got, want, atol):
    """Pose-by-pose equality *without* the finger-swap symmetry, plus width and contact order."""
    assert got.frame == want.frame == "base"
    np.testing.assert_allclose(to_numpy(got.poses), to_numpy(want.poses), atol=atol)
    np.testing.assert_allclose(to_numpy(got.widths), to_numpy(want.widths), atol=atol)
    np.testing.assert_allclose(to_numpy(got.contact_points()), to_numpy(want.contact_points()), atol=atol)
    dt, dr, dw = (to_numpy(e) for e in grasp_pose_errors(got, want, symmetric=False))
    assert dt.max() <= 10 * atol and dr.max() <= 10 * atol and dw.max() <= atol
    # and the twin is really a different pose (the test can tell the two apart)
    _, dr_twin, _ = grasp_pose_errors(got, want.swap_fingers(), symmetric=False)
    assert to_numpy(dr_twin).min() > 3.0


# ---------------------------------------------------------------------------- round trips
class TestRoundTrip:
    @pytest.mark.parametrize("dtype", [np.float64, np.float32, torch.float64, torch.float32])
    @pytest.mark.parametrize("frame", ["base", "camera"])
    @SETTINGS
    @given(data=st.data())
    def test_decode_encode_is_identity(self, data, frame, dtype):
        g64 = data.draw(tabletop_grasp_sets(n_max=8, frame=frame))
        g = as_dtype(g64, dtype)
        f = REP.encode(g, CTX)
        for v in f.values():
            assert type(v) is type(g.poses) and v.dtype == g.poses.dtype
        back = REP.decode(f, CTX)
        assert type(back.poses) is type(g.poses) and back.poses.dtype == g.poses.dtype
        want = CTX.grasps_in(g, "base", "test")
        assert_same_grasps(back, want, ATOL[dtype])

    @pytest.mark.parametrize("dtype", [np.float64, np.float32, torch.float64])
    @SETTINGS
    @given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 10))
    def test_encode_decode_is_identity(self, seed, n, dtype):
        f64 = random_fields(seed, n)
        if isinstance(dtype, torch.dtype):
            f = {k: torch.as_tensor(v, dtype=dtype) for k, v in f64.items()}
        else:
            f = {k: v.astype(dtype) for k, v in f64.items()}
        back = REP.encode(REP.decode(f, CTX), CTX)
        for k in f:
            np.testing.assert_allclose(to_numpy(back[k]), to_numpy(f[k]), atol=ATOL[dtype] * (10 if k == "phi" else 1))

    def test_boundary_phis_round_trip(self):
        # phi = 0 and pi are horizontal approaches (sin phi = 0): encode must return them, not -0 or a
        # value just outside [0, pi], and not raise.
        f = random_fields(11, 6)
        f["phi"] = np.array([0.0, math.pi, 0.0, math.pi, math.pi / 2, 1e-12])
        back = REP.encode(REP.decode(f, CTX), CTX)
        assert np.all((back["phi"] >= 0) & (back["phi"] <= math.pi))
        np.testing.assert_allclose(back["phi"], f["phi"], atol=1e-10)


# ---------------------------------------------------------------------------- vs reference
class TestReference:
    @pytest.mark.parametrize("frame", ["base", "camera"])
    @SETTINGS
    @given(data=st.data())
    def test_encode_matches_reference(self, data, frame):
        g = data.draw(tabletop_grasp_sets(n_max=8, frame=frame))
        f, ref = REP.encode(g, CTX), encode_reference(g, CTX)
        for k in ref:
            np.testing.assert_allclose(f[k], ref[k], atol=1e-12)

    @SETTINGS
    @given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 10))
    def test_decode_matches_reference(self, seed, n):
        f = random_fields(seed, n)
        got, ref = REP.decode(f, CTX), decode_reference(f, CTX)
        np.testing.assert_allclose(got.poses, ref.poses, atol=1e-12)
        np.testing.assert_allclose(got.widths, ref.widths, atol=1e-15)
        np.testing.assert_array_equal(got.contacts, ref.contacts)

    def test_float32_and_torch_match_reference(self):
        f = random_fields(5, 50)
        ref = decode_reference(f, CTX)
        got32 = REP.decode({k: v.astype(np.float32) for k, v in f.items()}, CTX)
        np.testing.assert_allclose(got32.poses, ref.poses, atol=2e-5)
        got_t = REP.decode({k: torch.as_tensor(v) for k, v in f.items()}, CTX)
        np.testing.assert_allclose(got_t.poses.numpy(), ref.poses, atol=1e-12)

    def test_representable_mask_matches_reference(self):
        # Mixed set: random orientations (about half approach upwards); mask == "reference encodes it".
        ctx = CTX
        g = random_tabletop_grasps(30, np.random.default_rng(9), ctx)
        flip = np.diag([1.0, -1.0, -1.0, 1.0])
        pick = np.random.default_rng(10).uniform(size=30) < 0.5
        poses = g.poses.copy()
        poses[pick] = poses[pick] @ flip
        mixed = replace(g, poses=poses, contacts=None)
        mask = REP.representable_mask(mixed, ctx)
        ok = []
        for i in range(len(mixed)):
            try:
                encode_reference(mixed.subset([i]), ctx)
                ok.append(True)
            except Exception:
                ok.append(False)
        np.testing.assert_array_equal(mask, ok)
        np.testing.assert_array_equal(mask, ~pick)


# ---------------------------------------------------------------------------- gradients
class TestGradients:
    def test_gradcheck_decode(self):
        f = random_fields(21, 4)
        f["phi"] = np.array([0.3, 1.2, 2.0, 2.9])  # away from the clamp edges
        inputs = tuple(torch.tensor(f[k], dtype=torch.float64, requires_grad=True) for k in ("P1", "P2", "phi"))

        def decode_pose(P1, P2, phi):
            g = REP.decode({"P1": P1, "P2": P2, "phi": phi}, CTX)
            return g.poses, g.widths

        assert torch.autograd.gradcheck(decode_pose, inputs, eps=1e-6, atol=1e-7)

    def test_gradcheck_encode(self):
        # Parametrise the grasps by raw closing / approach vectors, origin and width, orthonormalised by a
        # differentiable Gram-Schmidt, so every perturbed input is still a valid grasp.
        g = random_tabletop_grasps(3, np.random.default_rng(22), CTX).torch(dtype=torch.float64)
        inputs = tuple(
            a.clone().requires_grad_(True) for a in (g.poses[:, :3, 0], g.poses[:, :3, 2], g.poses[:, :3, 3], g.widths)
        )
        bottom = g.poses[:, 3:, :]

        def encode_fields(x_raw, z_raw, t, widths):
            x = x_raw / torch.linalg.vector_norm(x_raw, dim=-1, keepdim=True)
            z = z_raw - (z_raw * x).sum(-1, keepdim=True) * x
            z = z / torch.linalg.vector_norm(z, dim=-1, keepdim=True)
            R = torch.stack([x, torch.linalg.cross(z, x), z], dim=-1)
            T = torch.cat([torch.cat([R, t[:, :, None]], -1), bottom], -2)
            f = REP.encode(replace(g, poses=T, widths=widths, contacts=None), CTX)
            return f["P1"], f["P2"], f["phi"]

        assert torch.autograd.gradcheck(encode_fields, inputs, eps=1e-6, atol=1e-7)

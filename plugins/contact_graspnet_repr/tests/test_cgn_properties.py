"""Contact-GraspNet codec: round trips (hypothesis), vectorised vs reference, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit import GraspSet, grasp_pose_errors
from graspkit.testing import random_tabletop_grasps, tabletop_context, tabletop_grasp_sets
from graspkit_contact_graspnet import ContactGraspNetRepresentation
from graspkit_contact_graspnet.reference import decode_reference, encode_reference

REP = ContactGraspNetRepresentation()
CTX = tabletop_context()
PROP = settings(max_examples=30, deadline=None)


def random_fields(rng: np.random.Generator, n: int, *, orthogonal: bool = True, max_width: float = 0.08) -> dict:
    """Valid camera-frame fields: P1 in front of the camera, unit b, unit a with sin(a, b) >= 0.1,
    widths in [0, max_width]. With ``orthogonal=False`` a is not orthogonal to b."""
    P1 = rng.uniform([-0.3, -0.3, 0.2], [0.3, 0.3, 1.5], size=(n, 3))
    b = rng.normal(size=(n, 3))
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    a = rng.normal(size=(n, 3))
    a -= np.sum(a * b, axis=1, keepdims=True) * b
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    if not orthogonal:
        angle = rng.uniform(0.1, np.pi - 0.1, size=(n, 1))  # angle between b and the input approach
        a = np.cos(angle) * b + np.sin(angle) * a
    w = rng.uniform(0.0, max_width, size=n)
    w[0] = rng.choice([0.0, max_width, w[0]])
    return {"P1": P1, "n_x": b, "n_z": a, "w": w}


seeds = st.tuples(st.integers(0, 2**32 - 1), st.integers(1, 8))


def assert_same_grasps(decoded: GraspSet, expected: GraspSet, atol_t: float, atol_r: float) -> None:
    # The codec keeps the finger order (P1 is contact 0), so the comparison is *not* modulo the
    # 180-degree swap: symmetric=False.
    dt, dr, dw = (np.asarray(x) for x in grasp_pose_errors(decoded.numpy(), expected.numpy(), symmetric=False))
    assert dt.max() < atol_t and dr.max() < atol_r and dw.max() < atol_t


class TestRoundTrips:
    @PROP
    @given(tabletop_grasp_sets(frame="camera"))
    def test_decode_encode_camera_float64(self, g):
        out = REP.decode(REP.encode(g, CTX), CTX)
        assert out.frame == "camera" and out.poses.dtype == np.float64
        assert_same_grasps(out, g, 1e-12, 1e-12)
        np.testing.assert_allclose(out.contacts, g.contacts, atol=1e-12)

    @PROP
    @given(tabletop_grasp_sets(frame="base"))
    def test_decode_encode_base_float64(self, g):
        out = REP.decode(REP.encode(g, CTX), CTX)
        assert out.frame == "camera"
        assert_same_grasps(out, CTX.grasps_in(g, "camera", "test"), 1e-12, 1e-12)
        assert_same_grasps(CTX.grasps_in(out, "base", "test"), g, 1e-12, 1e-12)

    @PROP
    @given(tabletop_grasp_sets(frame="camera"))
    def test_decode_encode_float32(self, g):
        g32 = GraspSet(poses=g.poses.astype(np.float32), widths=g.widths.astype(np.float32), frame="camera")
        f = REP.encode(g32, CTX)
        assert all(v.dtype == np.float32 for v in f.values())
        out = REP.decode(f, CTX)
        assert out.poses.dtype == np.float32
        assert_same_grasps(out, g, 1e-5, 1e-5)

    @PROP
    @given(tabletop_grasp_sets(frame="base"))
    def test_decode_encode_torch_float64(self, g):
        gt = g.torch(dtype=torch.float64)
        f = REP.encode(gt, CTX)
        assert all(isinstance(v, torch.Tensor) and v.dtype == torch.float64 for v in f.values())
        out = REP.decode(f, CTX)
        assert isinstance(out.poses, torch.Tensor)
        assert_same_grasps(out, CTX.grasps_in(g, "camera", "test"), 1e-12, 1e-12)

    @PROP
    @given(seeds)
    def test_encode_decode_fields(self, seed_n):
        seed, n = seed_n
        f = random_fields(np.random.default_rng(seed), n)
        back = REP.encode(REP.decode(f, CTX), CTX)
        for k in f:
            np.testing.assert_allclose(back[k], f[k], atol=1e-12, err_msg=k)

    @PROP
    @given(seeds)
    def test_encode_decode_non_orthogonal_fields_orthogonalises(self, seed_n):
        seed, n = seed_n
        f = random_fields(np.random.default_rng(seed), n, orthogonal=False)
        back = REP.encode(REP.decode(f, CTX), CTX)
        a, b = f["n_z"], f["n_x"]
        a_orth = a - np.sum(a * b, axis=1, keepdims=True) * b
        a_orth /= np.linalg.norm(a_orth, axis=1, keepdims=True)
        np.testing.assert_allclose(back["n_z"], a_orth, atol=1e-12)
        for k in ("P1", "n_x", "w"):
            np.testing.assert_allclose(back[k], f[k], atol=1e-12, err_msg=k)


class TestAgainstReference:
    @PROP
    @given(seeds, st.booleans())
    def test_decode(self, seed_n, orthogonal):
        seed, n = seed_n
        rng = np.random.default_rng(seed)
        f = random_fields(rng, n, orthogonal=orthogonal)
        f["n_x"] = f["n_x"] * rng.uniform(0.9995, 1.0005, size=(n, 1))  # within the unit tolerance
        fast, slow = REP.decode(f, CTX), decode_reference(f, CTX)
        np.testing.assert_allclose(fast.poses, slow.poses, atol=1e-13)
        np.testing.assert_allclose(fast.contacts, slow.contacts, atol=1e-13)
        np.testing.assert_array_equal(fast.widths, slow.widths)

    @PROP
    @given(seeds, st.sampled_from(["camera", "base"]))
    def test_encode(self, seed_n, frame):
        seed, n = seed_n
        g = random_tabletop_grasps(n, np.random.default_rng(seed), CTX, frame=frame)
        fast, slow = REP.encode(g, CTX), encode_reference(g, CTX)
        for k in slow:
            np.testing.assert_allclose(fast[k], slow[k], atol=1e-13, err_msg=k)

    def test_reference_matches_hand_worked_example(self):
        # P1 = (0, 0, 0.5), b = +x, a = +z, w = 0.04 -> R = I, t = (0.02, 0, 0.3966)
        f = {"P1": np.array([[0.0, 0, 0.5]]), "n_x": np.array([[1.0, 0, 0]]), "n_z": np.array([[0, 0, 1.0]])}
        g = decode_reference({**f, "w": np.array([0.04])}, CTX)
        np.testing.assert_allclose(g.poses[0, :3, 3], [0.02, 0.0, 0.3966], atol=1e-15)
        np.testing.assert_allclose(encode_reference(g, CTX)["P1"], f["P1"], atol=1e-15)


class TestGradients:
    def test_gradcheck_decode(self):
        f = random_fields(np.random.default_rng(7), 3, orthogonal=False)
        f["w"] = np.clip(f["w"], 0.01, 0.07)  # keep finite differences inside [0, max_width]
        inputs = tuple(torch.tensor(f[k], dtype=torch.float64, requires_grad=True) for k in ("P1", "n_x", "n_z", "w"))

        def decode(P1, n_x, n_z, w):
            g = REP.decode({"P1": P1, "n_x": n_x, "n_z": n_z, "w": w}, CTX)
            return g.poses, g.contacts

        assert torch.autograd.gradcheck(decode, inputs, eps=1e-6, atol=1e-8)

    def test_gradient_is_zero_along_the_unit_normalisation(self):
        # Renormalisation makes the pose invariant to scaling n_x / n_z: d pose / d n_x . n_x = 0.
        f = random_fields(np.random.default_rng(8), 1)
        n_x = torch.tensor(f["n_x"], requires_grad=True)
        g = REP.decode({**{k: torch.tensor(v) for k, v in f.items() if k != "n_x"}, "n_x": n_x}, CTX)
        for i in range(3):
            for j in range(4):
                (grad,) = torch.autograd.grad(g.poses[0, i, j], n_x, retain_graph=True)
                assert float((grad * n_x.detach()).sum()) == pytest.approx(0.0, abs=1e-12)

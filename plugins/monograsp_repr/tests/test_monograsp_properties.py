"""MonoGraspNet codec: round trips, agreement with the per-grasp reference, constraints, gradients."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit import GraspSet, grasp_pose_errors
from graspkit.core import se3
from graspkit.core.arrays import to_numpy
from graspkit.core.errors import InfeasibleAngleError
from graspkit.testing import random_tabletop_grasps, tabletop_context, tabletop_grasp_sets
from graspkit_monograsp import MonoGraspRepresentation
from graspkit_monograsp.reference import decode_reference, encode_reference

REP = MonoGraspRepresentation()
CTX = tabletop_context()  # the context tabletop_grasp_sets() draws for
TILTED = tabletop_context(
    eye=(0.3, -0.3, 0.6), platform_normal=np.array([math.sin(0.2), 0.0, math.cos(0.2)]), angle_policy="clamp"
)
SETTINGS = settings(max_examples=30, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def random_fields(rng: np.random.Generator, n: int, ctx, *, feasible: bool = True, min_s: float = 0.1):
    """Random float64 fields: P1 pixel inside the image, d in [0.3, 1.2], w in [0, max_width], closing
    axis at least ``min_s`` (sine) away from the platform normal; ``phi`` strictly inside the feasible
    range (5 %..95 % of it) if ``feasible``, else anywhere in [-0.5, pi + 0.5]."""
    R_bc = np.asarray(ctx.T_base_from_cam)[:3, :3]
    nrm = np.asarray(ctx.platform_normal)
    n_x = np.empty((0, 3))
    while n_x.shape[0] < n:
        v = rng.normal(size=(4 * n, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        s = np.sqrt(1 - ((v @ R_bc.T) @ nrm) ** 2)
        n_x = np.concatenate([n_x, v[s >= min_s]])
    n_x = n_x[:n]
    s = np.sqrt(1 - ((n_x @ R_bc.T) @ nrm) ** 2)
    intr = ctx.intrinsics
    if feasible:
        lo = np.arccos(s)
        phi = lo + (np.pi - 2 * lo) * rng.uniform(0.05, 0.95, size=n)
    else:
        phi = rng.uniform(-0.5, np.pi + 0.5, size=n)
    return {
        "n_x": n_x,
        "p": np.stack([rng.uniform(0, intr.width - 1, n), rng.uniform(0, intr.height - 1, n)], axis=1),
        "d": rng.uniform(0.3, 1.2, n),
        "w": rng.uniform(0.0, 1.0, n) * ctx.gripper.max_width,
        "phi": phi,
    }


def assert_same_grasps(a: GraspSet, b: GraspSet, atol: float) -> None:
    """Exact correspondence (no finger-swap symmetry: the representation fixes P1)."""
    dt, dr, dw = (to_numpy(x) for x in grasp_pose_errors(a, b, symmetric=False))
    assert dt.max(initial=0) < atol and dr.max(initial=0) < atol and dw.max(initial=0) < atol, (dt, dr, dw)


# ---------------------------------------------------------------------------- round trips
@SETTINGS
@given(grasps=tabletop_grasp_sets(frame="base"))
def test_decode_encode_round_trip_base_float64(grasps):
    back = REP.decode(REP.encode(grasps, CTX), CTX)
    assert back.frame == "base"
    assert_same_grasps(back, grasps, 1e-9)
    np.testing.assert_allclose(back.contacts, grasps.contacts, atol=1e-10)


@SETTINGS
@given(grasps=tabletop_grasp_sets(frame="camera"))
def test_decode_encode_round_trip_camera_frame(grasps):
    back = REP.decode(REP.encode(grasps, CTX), CTX)
    assert_same_grasps(back, CTX.grasps_in(grasps, "base", "test"), 1e-9)


@SETTINGS
@given(grasps=tabletop_grasp_sets(frame="base"))
def test_decode_encode_round_trip_float32(grasps):
    poses, widths = grasps.poses.astype(np.float32), grasps.widths.astype(np.float32)
    g32 = GraspSet(poses=poses, widths=widths, frame="base", gripper=CTX.gripper)
    fields = REP.encode(g32, CTX)
    assert all(v.dtype == np.float32 for v in fields.values())
    back = REP.decode(fields, CTX)
    assert back.poses.dtype == np.float32
    assert_same_grasps(back.numpy(), grasps, 2e-4)


@SETTINGS
@given(grasps=tabletop_grasp_sets(frame="camera"))
def test_decode_encode_round_trip_torch_float64(grasps):
    gt = grasps.torch(dtype=torch.float64)
    fields = REP.encode(gt, CTX)
    assert all(isinstance(v, torch.Tensor) for v in fields.values())
    back = REP.decode(fields, CTX)
    assert isinstance(back.poses, torch.Tensor)
    assert_same_grasps(back.numpy(), CTX.grasps_in(grasps, "base", "test"), 1e-9)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 8), tilted=st.booleans())
def test_encode_decode_round_trip_feasible_fields(seed, n, tilted):
    ctx = TILTED if tilted else CTX
    f = random_fields(np.random.default_rng(seed), n, ctx)
    out = REP.encode(REP.decode(f, ctx), ctx)
    for k in f:
        np.testing.assert_allclose(out[k], f[k], atol=1e-8 if k == "p" else 1e-10, err_msg=k)


# ---------------------------------------------------------------------------- reference
@SETTINGS
@given(seed=seeds, n=st.integers(1, 8), tilted=st.booleans(), feasible=st.booleans())
def test_decode_matches_reference(seed, n, tilted, feasible):
    ctx = TILTED if tilted else CTX
    f = random_fields(np.random.default_rng(seed), n, ctx, feasible=feasible)
    fast, slow = REP.decode(f, ctx), decode_reference(f, ctx)
    np.testing.assert_allclose(fast.contacts, slow.contacts, atol=1e-12)
    # On (clamped) or near the feasibility boundary n_y = alpha u + sqrt(1 - alpha^2) v is
    # ill-conditioned: the reference's double root of its quadratic is only good to ~sqrt(eps)/s
    # (s >= 0.1 here), while the closed form's clipped alpha is exact. Elsewhere: full precision.
    lo, hi = REP.phi_range(f, ctx)
    interior = (f["phi"] > lo + 1e-3) & (f["phi"] < hi - 1e-3)
    np.testing.assert_allclose(fast.poses[interior], slow.poses[interior], atol=1e-12)
    np.testing.assert_allclose(fast.poses[~interior], slow.poses[~interior], atol=1e-6)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 8), tilted=st.booleans(), frame=st.sampled_from(["base", "camera"]))
def test_encode_matches_reference(seed, n, tilted, frame):
    ctx = TILTED if tilted else CTX
    grasps = random_tabletop_grasps(n, np.random.default_rng(seed), ctx, frame=frame)
    fast, slow = REP.encode(grasps, ctx), encode_reference(grasps, ctx)
    for k in slow:
        np.testing.assert_allclose(fast[k], slow[k], atol=1e-8 if k == "p" else 1e-10, err_msg=k)


def test_reference_and_codec_agree_on_raise_policy():
    ctx = tabletop_context(angle_policy="raise")
    f = random_fields(np.random.default_rng(3), 64, ctx, feasible=False)
    lo, hi = REP.phi_range(f, ctx)
    infeasible = (f["phi"] < lo - 1e-6) | (f["phi"] > hi + 1e-6)
    assert infeasible.any() and not infeasible.all()
    for raiser in (REP.decode, decode_reference):
        with pytest.raises(InfeasibleAngleError):
            raiser(f, ctx)
        raiser({k: v[~infeasible] for k, v in f.items()}, ctx)


# ---------------------------------------------------------------------------- constraints
@SETTINGS
@given(seed=seeds, n=st.integers(1, 8), tilted=st.booleans())
def test_decoded_pose_constraints(seed, n, tilted):
    ctx = TILTED if tilted else CTX
    f = random_fields(np.random.default_rng(seed), n, ctx)
    g = REP.decode(f, ctx)
    nrm = ctx.platform_normal
    R = g.rotations
    np.testing.assert_allclose(R[:, :, 1] @ nrm, np.cos(f["phi"]), atol=1e-12)  # n_y . n = cos phi
    assert (R[:, :, 2] @ nrm < 0).all()  # approach towards the platform
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # closing axis is the camera-frame n_x in the base frame, contacts w apart along it
    R_bc = np.asarray(ctx.T_base_from_cam)[:3, :3]
    np.testing.assert_allclose(R[:, :, 0], f["n_x"] @ R_bc.T, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(g.contacts[:, 1] - g.contacts[:, 0], axis=1), f["w"], atol=1e-12)
    # P1 projects to p at depth d; the canonical pose reproduces the contacts
    P1_cam = se3.transform_points(se3.pose_inverse(np.asarray(ctx.T_base_from_cam)), g.contacts[:, 0])
    uv, depth = ctx.intrinsics.project_with_depth(P1_cam)
    np.testing.assert_allclose(uv, f["p"], atol=1e-8)
    np.testing.assert_allclose(depth, f["d"], atol=1e-12)
    np.testing.assert_allclose(g.contact_points(), g.contacts, atol=1e-12)


@SETTINGS
@given(seed=seeds, n=st.integers(1, 8))
def test_clamped_decode_constraints(seed, n):
    f = random_fields(np.random.default_rng(seed), n, CTX, feasible=False)
    g = REP.decode(f, CTX)
    lo, hi = REP.phi_range(f, CTX)
    nrm = CTX.platform_normal
    R = g.rotations
    # n_y . n = cos of the nearest feasible angle; approach never points away from the platform
    np.testing.assert_allclose(R[:, :, 1] @ nrm, np.cos(np.clip(f["phi"], lo, hi)), atol=1e-12)
    assert (R[:, :, 2] @ nrm <= 1e-12).all()
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


# ---------------------------------------------------------------------------- gradients
def test_gradcheck_decode_float64():
    f = random_fields(np.random.default_rng(7), 4, CTX)
    names = ["n_x", "p", "d", "w", "phi"]
    inputs = tuple(torch.tensor(f[k], dtype=torch.float64, requires_grad=True) for k in names)

    def fn(*args):
        g = REP.decode(dict(zip(names, args)), CTX)
        return g.poses, g.contacts

    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-6)


def test_gradients_match_reference_finite_differences_in_phi():
    """d(n_y)/d(phi) from autograd equals the reference decoder's central difference."""
    f = random_fields(np.random.default_rng(11), 3, CTX)
    phi = torch.tensor(f["phi"], requires_grad=True)
    tf = {k: torch.tensor(v) for k, v in f.items() if k != "phi"}
    g = REP.decode({**tf, "phi": phi}, CTX)
    grad = torch.autograd.grad(g.rotations[:, :, 1].sum(), phi)[0].numpy()
    h = 1e-6
    plus = decode_reference({**f, "phi": f["phi"] + h}, CTX).rotations[:, :, 1].sum(axis=1)
    minus = decode_reference({**f, "phi": f["phi"] - h}, CTX).rotations[:, :, 1].sum(axis=1)
    np.testing.assert_allclose(grad, (plus - minus) / (2 * h), atol=1e-6)


def test_encode_is_differentiable_in_torch():
    """Gradients of the encoded fields w.r.t. the poses equal finite differences of encode_reference
    along a tangent direction that keeps the poses rigid (rotation about the base z axis)."""
    grasps = random_tabletop_grasps(3, np.random.default_rng(5), CTX)
    theta = torch.zeros((), dtype=torch.float64, requires_grad=True)
    c, s = torch.cos(theta), torch.sin(theta)
    zero, one = torch.zeros_like(theta), torch.ones_like(theta)
    Rz = torch.stack([torch.stack([c, -s, zero]), torch.stack([s, c, zero]), torch.stack([zero, zero, one])])
    Rz4 = torch.cat([torch.cat([Rz, torch.zeros(3, 1, dtype=torch.float64)], 1), torch.eye(4, dtype=torch.float64)[3:]])
    poses = Rz4 @ torch.as_tensor(grasps.poses)
    moved = GraspSet(poses=poses, widths=torch.as_tensor(grasps.widths), frame="base", gripper=CTX.gripper)
    fields = REP.encode(moved, CTX)
    total = sum(v.sum() for v in fields.values())
    (grad,) = torch.autograd.grad(total, theta)
    h = 1e-6

    def ref_total(angle):
        Rh = np.eye(4)
        Rh[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
        g = GraspSet(poses=Rh @ grasps.poses, widths=grasps.widths, frame="base", gripper=CTX.gripper)
        return sum(v.sum() for v in encode_reference(g, CTX).values())

    assert float(grad) == pytest.approx((ref_total(h) - ref_total(-h)) / (2 * h), rel=1e-6, abs=1e-6)


# ---------------------------------------------------------------------------- camera side
@SETTINGS
@given(seed=seeds, n=st.integers(1, 40), tilted=st.booleans())
def test_camera_side_keeps_the_mirror_that_approaches_along_the_view(seed, n, tilted):
    """Of ``phi`` and ``pi - phi`` (the mirror grasps about the closing axis) ``camera_side`` keeps
    the one whose decoded approach is closer to the camera's optical axis; nothing else changes,
    the result is a member of the pair, and applying it twice changes nothing."""
    ctx = TILTED if tilted else CTX
    f = random_fields(np.random.default_rng(seed), n, ctx)
    out = REP.camera_side(f, ctx)
    for k in ("n_x", "p", "d", "w"):
        np.testing.assert_array_equal(out[k], f[k])
    assert np.all(np.isclose(out["phi"], f["phi"]) | np.isclose(out["phi"], math.pi - f["phi"]))
    z_cam = np.asarray(ctx.T_base_from_cam)[:3, 2]
    chosen = REP.decode(out, ctx).approach @ z_cam
    mirror = REP.decode({**out, "phi": math.pi - out["phi"]}, ctx).approach @ z_cam
    assert np.all(chosen >= mirror - 1e-9)
    np.testing.assert_array_equal(REP.camera_side(out, ctx)["phi"], out["phi"])


def test_camera_side_torch_matches_numpy():
    f = random_fields(np.random.default_rng(3), 25, TILTED)
    t = REP.camera_side({k: torch.from_numpy(v) for k, v in f.items()}, TILTED)
    assert isinstance(t["phi"], torch.Tensor)
    np.testing.assert_allclose(t["phi"].numpy(), REP.camera_side(f, TILTED)["phi"], atol=1e-15)

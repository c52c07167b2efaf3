"""MonoGraspNet codec: hand-worked examples, clamp rule, degenerate grasps, bad input, registry."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

import graspkit
from graspkit import CameraIntrinsics, CodecContext, GraspSet, Representation
from graspkit.core import se3
from graspkit.core.errors import (
    ConfigError,
    ContextError,
    DegenerateGraspError,
    FieldError,
    InfeasibleAngleError,
    NonFiniteError,
    ShapeError,
    UnrepresentableGraspError,
    WidthError,
)
from graspkit.testing import random_tabletop_grasps, tabletop_context
from graspkit_monograsp import MonoGraspRepresentation
from graspkit_monograsp.reference import decode_reference

SQ3 = math.sqrt(3.0)
A = math.sqrt(0.5)  # cos/sin of 45 degrees


def down_context(**kw) -> CodecContext:
    """Camera at (0, 0, 1) looking straight down: x_cam = x_base, y_cam = -y_base, z_cam = -z_base."""
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = (1, 0, 0), (0, -1, 0), (0, 0, -1), (0, 0, 1)
    K = CameraIntrinsics(fx=500.0, fy=500.0, cx=160.0, cy=120.0, width=320, height=240)
    return CodecContext(intrinsics=K, T_base_from_cam=T, **kw)


def fields_of(n_x, phi, p=(160.0, 120.0), d=0.9, w=0.04) -> dict[str, np.ndarray]:
    """Fields for len(phi) grasps sharing p, d, w (n_x one row or one per grasp)."""
    phi = np.asarray(phi, dtype=np.float64).reshape(-1)
    N = phi.shape[0]
    n_x = np.broadcast_to(np.asarray(n_x, dtype=np.float64), (N, 3)).copy()
    return {
        "n_x": n_x,
        "p": np.tile(np.asarray(p, dtype=np.float64), (N, 1)),
        "d": np.full(N, d),
        "w": np.full(N, w),
        "phi": phi,
    }


REP = MonoGraspRepresentation()


# ---------------------------------------------------------------------------- declaration
def test_field_specs_and_protocol():
    assert REP.name == "monograsp" and REP.output_frame == "base"
    table = {f.name: (f.shape, f.units, f.frame) for f in REP.fields}
    assert table == {
        "n_x": ((3,), "1", "camera"),
        "p": ((2,), "px", "pixel"),
        "d": ((), "m", "camera"),
        "w": ((), "m", "none"),
        "phi": ((), "rad", "base"),
    }
    assert isinstance(REP, Representation)


# ---------------------------------------------------------------------------- hand-worked examples
def test_decode_hand_worked_phi_half_pi_and_pi_third():
    ctx = down_context()
    g = REP.decode(fields_of((1.0, 0.0, 0.0), [math.pi / 2, math.pi / 3]), ctx)
    assert g.frame == "base" and g.gripper == ctx.gripper
    # P1 = 0.9 * K^-1 [160, 120, 1] = (0, 0, 0.9) cam -> (0, 0, 0.1) base; P2 = P1 + 0.04 x
    np.testing.assert_allclose(g.contacts[:, 0], [[0, 0, 0.1]] * 2, atol=1e-15)
    np.testing.assert_allclose(g.contacts[:, 1], [[0.04, 0, 0.1]] * 2, atol=1e-15)
    np.testing.assert_allclose(g.closing, [[1, 0, 0]] * 2, atol=1e-15)
    # phi = pi/2: n_y = (0, -1, 0), n_z = (0, 0, -1), t = centre - 0.1034 n_z
    np.testing.assert_allclose(g.rotations[0, :, 1], [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(g.approach[0], [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(g.translations[0], [0.02, 0, 0.2034], atol=1e-15)
    # phi = pi/3: n_y = (0, -sqrt3/2, 1/2), n_z = n_x x n_y = (0, -1/2, -sqrt3/2)
    np.testing.assert_allclose(g.rotations[1, :, 1], [0, -SQ3 / 2, 0.5], atol=1e-15)
    np.testing.assert_allclose(g.approach[1], [0, -0.5, -SQ3 / 2], atol=1e-15)
    np.testing.assert_allclose(g.translations[1], [0.02, 0.1034 * 0.5, 0.1 + 0.1034 * SQ3 / 2], atol=1e-15)
    np.testing.assert_allclose(g.centers(), [[0.02, 0, 0.1]] * 2, atol=1e-15)
    # the canonical pose reproduces the decoded contacts exactly
    np.testing.assert_allclose(g.contact_points(), g.contacts, atol=1e-15)


def test_decode_off_centre_pixel_and_depth_is_camera_z():
    # p = (210, 95), d = 0.5: P1_cam = (0.05, -0.025, 0.5) -> base (0.05, 0.025, 0.5)
    ctx = down_context()
    g = REP.decode(fields_of((0.0, 1.0, 0.0), [math.pi / 2], p=(210.0, 95.0), d=0.5, w=0.02), ctx)
    np.testing.assert_allclose(g.contacts[0, 0], [0.05, 0.025, 0.5], atol=1e-15)
    # n_x cam (0, 1, 0) -> base (0, -1, 0); P2 = P1 + 0.02 n_x
    np.testing.assert_allclose(g.contacts[0, 1], [0.05, 0.005, 0.5], atol=1e-15)
    np.testing.assert_allclose(g.approach[0], [0, 0, -1], atol=1e-15)


def test_encode_hand_worked_inverts_decode():
    ctx = down_context()
    f = fields_of((1.0, 0.0, 0.0), [math.pi / 2, math.pi / 3])
    out = REP.encode(REP.decode(f, ctx), ctx)
    for k in f:
        np.testing.assert_allclose(out[k], f[k], atol=1e-12, err_msg=k)
    # the same grasps handed over in the camera frame give the same fields
    cam = ctx.grasps_in(REP.decode(f, ctx), "camera", "test")
    out_cam = REP.encode(cam, ctx)
    for k in f:
        np.testing.assert_allclose(out_cam[k], f[k], atol=1e-12, err_msg=k)


def test_encode_uses_first_contact_and_swapped_twin_differs():
    """P1 is the ``-x`` contact; the finger-swapped twin encodes the other contact, -n_x, pi - phi."""
    ctx = down_context()
    g = REP.decode(fields_of((1.0, 0.0, 0.0), [math.pi / 3]), ctx)
    twin = REP.encode(g.swap_fingers(), ctx)
    # P2 = (0.04, 0, 0.1) base = (0.04, 0, 0.9) cam -> u = 160 + 500 * 0.04 / 0.9
    np.testing.assert_allclose(twin["p"][0], [160 + 500 * 0.04 / 0.9, 120.0], atol=1e-9)
    np.testing.assert_allclose(twin["n_x"][0], [-1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(twin["phi"][0], 2 * math.pi / 3, atol=1e-12)
    back = REP.decode(twin, ctx)
    np.testing.assert_allclose(back.poses, g.swap_fingers().poses, atol=1e-12)


def test_platform_normal_from_context():
    """A tilted platform: the constraint n_y . n = cos phi uses context.platform_normal."""
    n = np.array([0.0, math.sin(0.3), math.cos(0.3)])
    ctx = down_context(platform_normal=n)
    g = REP.decode(fields_of((1.0, 0.0, 0.0), [1.1]), ctx)
    assert se3.dot(g.rotations[0, :, 1], n) == pytest.approx(math.cos(1.1), abs=1e-14)
    assert se3.dot(g.approach[0], n) < 0


# ---------------------------------------------------------------------------- clamp rule
# n_x base = (a, 0, a) (45 degrees from the platform normal): s = a, phi feasible in [pi/4, 3pi/4].
NX45_CAM = (A, 0.0, -A)


def test_clamp_rule_hand_worked():
    ctx = down_context()
    g = REP.decode(fields_of(NX45_CAM, [0.1, -0.2, 3.0, math.pi + 0.3, math.pi / 4, 3 * math.pi / 4]), ctx)
    # Clipped angles give alpha = +-1 exactly; the exact boundary angles (indices 4, 5) carry the
    # rounding of pi/4 in the input, amplified by beta = sqrt(1 - alpha^2) to ~sqrt(eps) = 1.5e-8.
    tol = {0: 1e-15, 1: 1e-15, 2: 1e-15, 3: 1e-15, 4: 1e-7, 5: 1e-7}
    # below the range -> phi = pi/4: alpha = 1, beta = 0: n_y = u = (-a, 0, a), n_z = v = (0, -1, 0)
    for i in (0, 1, 4):
        np.testing.assert_allclose(g.rotations[i, :, 1], [-A, 0, A], atol=tol[i])
        np.testing.assert_allclose(g.approach[i], [0, -1, 0], atol=tol[i])
    # above the range -> phi = 3pi/4: n_y = -u, n_z = -v = (0, 1, 0)
    for i in (2, 3, 5):
        np.testing.assert_allclose(g.rotations[i, :, 1], [A, 0, -A], atol=tol[i])
        np.testing.assert_allclose(g.approach[i], [0, 1, 0], atol=tol[i])
    # the clamped approach is horizontal
    np.testing.assert_allclose(se3.dot(g.approach[:4], ctx.platform_normal), 0.0, atol=1e-15)


def test_clamp_equals_nearest_feasible_angle():
    ctx = down_context()
    lo, hi = REP.phi_range(fields_of(NX45_CAM, [0.0]), ctx)
    assert float(lo[0]) == pytest.approx(math.pi / 4, abs=1e-12)
    assert float(hi[0]) == pytest.approx(3 * math.pi / 4, abs=1e-12)
    phis = np.array([-1.0, 0.0, 0.5, 1.0, 2.0, 2.5, 3.5])
    clamped = REP.decode(fields_of(NX45_CAM, phis), ctx)
    nearest = REP.decode(fields_of(NX45_CAM, np.clip(phis, math.pi / 4, 3 * math.pi / 4)), ctx)
    # exact boundary angles in floating point: beta = sqrt(1 - alpha^2) turns eps into ~1.5e-8
    np.testing.assert_allclose(clamped.poses, nearest.poses, atol=1e-7)
    # a horizontal closing axis admits every angle in [0, pi]
    lo, hi = REP.phi_range(fields_of((1.0, 0.0, 0.0), [0.0]), ctx)
    np.testing.assert_allclose([float(lo[0]), float(hi[0])], [0.0, math.pi], atol=1e-12)


@pytest.mark.parametrize("bad_phi", [0.1, 3.0, -0.2, math.pi + 0.3])
def test_raise_policy_names_index(bad_phi):
    ctx = down_context(angle_policy="raise")
    f = fields_of(NX45_CAM, [math.pi / 2, bad_phi, math.pi / 3])
    with pytest.raises(InfeasibleAngleError, match=r"\[1\]"):
        REP.decode(f, ctx)
    with pytest.raises(InfeasibleAngleError):
        decode_reference(f, ctx)


def test_raise_policy_accepts_rounding_at_the_boundary():
    ctx_raise, ctx_clamp = down_context(angle_policy="raise"), down_context()
    f = fields_of(NX45_CAM, [math.pi / 4 - 1e-12, 3 * math.pi / 4 + 1e-12])
    np.testing.assert_allclose(REP.decode(f, ctx_raise).poses, REP.decode(f, ctx_clamp).poses, atol=0)
    f = fields_of((1.0, 0.0, 0.0), [-1e-10, math.pi + 1e-10])
    g = REP.decode(f, ctx_raise)
    np.testing.assert_allclose(g.rotations[:, :, 1], [[0, 0, 1], [0, 0, -1]], atol=1e-7)


def test_clamped_gradients_are_finite():
    ctx = down_context()
    f = {k: torch.tensor(v, requires_grad=True) for k, v in fields_of(NX45_CAM, [0.1, math.pi / 4, 3.0, -0.5]).items()}
    g = REP.decode(f, ctx)
    (g.poses.sum() + g.contacts.sum()).backward()
    for k, t in f.items():
        assert torch.isfinite(t.grad).all(), k
    # clipped below / above the range: phi has no influence
    assert f["phi"].grad[0] == 0 and f["phi"].grad[2] == 0 and f["phi"].grad[3] == 0


# ---------------------------------------------------------------------------- degenerate
def test_degenerate_closing_axis_raises_and_mask_filters():
    ctx = down_context()
    # n_x cam (0, 0, -1) -> base (0, 0, 1) = n;  (0, 0, 1) -> -n
    n_x = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0], [0, 0, 1.0]])
    f = fields_of(n_x, [math.pi / 2] * 4)
    with pytest.raises(DegenerateGraspError, match=r"\[1, 3\]"):
        REP.decode(f, ctx)
    mask = REP.degenerate_mask(f, ctx)
    assert mask.dtype == bool
    np.testing.assert_array_equal(mask, [False, True, False, True])
    good = REP.decode({k: v[~mask] for k, v in f.items()}, ctx)
    assert len(good) == 2
    tmask = REP.degenerate_mask({k: torch.as_tensor(v) for k, v in f.items()}, ctx)
    assert isinstance(tmask, torch.Tensor) and tmask.dtype == torch.bool
    assert tmask.tolist() == [False, True, False, True]


def test_min_sin_option():
    ctx = down_context()
    eps = 1e-3  # sin of the angle between n_x and n
    n_x_cam = (eps, 0.0, -math.sqrt(1 - eps**2))
    f = fields_of(n_x_cam, [math.pi / 2])
    g = REP.decode(f, ctx)  # default min_sin = 1e-6
    assert se3.dot(g.rotations[0, :, 1], ctx.platform_normal) == pytest.approx(0.0, abs=1e-12)
    strict = MonoGraspRepresentation(min_sin=1e-2)
    with pytest.raises(DegenerateGraspError, match=r"\[0\]"):
        strict.decode(f, ctx)
    assert strict.degenerate_mask(f, ctx).tolist() == [True]
    assert not bool(REP.degenerate_mask(f, ctx)[0])


@pytest.mark.parametrize("kw", [{"min_sin": 0.0}, {"min_sin": 1.0}, {"min_sin": -1e-3}, {"approach_tol": -1.0}])
def test_bad_constructor_options(kw):
    with pytest.raises(ConfigError):
        MonoGraspRepresentation(**kw)


# ---------------------------------------------------------------------------- bad input (decode)
def good_fields(n: int = 3) -> dict[str, np.ndarray]:
    return fields_of((1.0, 0.0, 0.0), np.linspace(1.0, 2.0, n))


def test_decode_missing_and_unknown_field():
    ctx = down_context()
    f = good_fields()
    del f["phi"]
    with pytest.raises(FieldError, match="missing"):
        REP.decode(f, ctx)
    f = good_fields()
    f["score"] = np.ones(3)
    with pytest.raises(FieldError, match="unknown"):
        REP.decode(f, ctx)
    with pytest.raises(FieldError):
        REP.decode([1, 2, 3], ctx)


@pytest.mark.parametrize(
    ("name", "value"),
    [("p", np.zeros((3, 3))), ("n_x", np.zeros((3, 2))), ("d", np.ones((3, 1))), ("w", np.full(2, 0.01))],
)
def test_decode_bad_shapes(name, value):
    f = good_fields()
    f[name] = value
    with pytest.raises(ShapeError, match=name):
        REP.decode(f, down_context())


@pytest.mark.parametrize("name", ["n_x", "p", "d", "w", "phi"])
def test_decode_nan(name):
    f = good_fields()
    f[name] = f[name].copy()
    f[name][1] = np.nan
    with pytest.raises(NonFiniteError, match=r"\[1\]"):
        REP.decode(f, down_context())


def test_decode_depth_must_be_positive():
    f = good_fields()
    f["d"] = np.array([0.5, 0.0, -0.2])
    with pytest.raises(FieldError, match=r"d: .*\[1, 2\]"):
        REP.decode(f, down_context())


def test_decode_n_x_unit_check_and_renormalisation():
    ctx = down_context()
    f = good_fields()
    f["n_x"] = f["n_x"] * np.array([[1.0], [1.01], [1.0]])
    with pytest.raises(FieldError, match=r"n_x.*\[1\]"):
        REP.decode(f, ctx)
    f = good_fields()
    scaled = dict(f, n_x=f["n_x"] * 1.0005)  # within the 1e-3 tolerance: renormalised
    np.testing.assert_allclose(REP.decode(scaled, ctx).poses, REP.decode(f, ctx).poses, atol=1e-15)


def test_decode_width_bounds():
    ctx = down_context()
    f = good_fields()
    f["w"] = np.array([0.01, 0.081, 0.02])
    with pytest.raises(WidthError, match=r"\[1\]"):
        REP.decode(f, ctx)
    f["w"] = np.array([0.01, -0.001, 0.02])
    with pytest.raises(WidthError, match=r"\[1\]"):
        REP.decode(f, ctx)
    f["w"] = np.array([0.0, 0.08, 0.02])  # both bounds are admissible
    assert len(REP.decode(f, ctx)) == 3


def test_missing_context_parts():
    f = good_fields()
    ctx = down_context()
    no_T = replace(ctx, T_base_from_cam=None)
    no_K = replace(ctx, intrinsics=None)
    for c in (no_T, no_K):
        with pytest.raises(ContextError):
            REP.decode(f, c)
    with pytest.raises(ContextError):
        REP.degenerate_mask(f, no_T)
    g = REP.decode(f, ctx)
    for c in (no_T, no_K):
        with pytest.raises(ContextError):
            REP.encode(g, c)


def test_empty_batch():
    ctx = down_context()
    f = {k: v[:0] for k, v in good_fields().items()}
    g = REP.decode(f, ctx)
    assert len(g) == 0
    out = REP.encode(g, ctx)
    assert out["n_x"].shape == (0, 3) and out["phi"].shape == (0,)


def test_backend_and_dtype_are_kept():
    ctx = down_context()
    f32 = {k: v.astype(np.float32) for k, v in good_fields().items()}
    g = REP.decode(f32, ctx)
    assert g.poses.dtype == np.float32
    assert all(v.dtype == np.float32 for v in REP.encode(g, ctx).values())
    gt = REP.decode({k: torch.as_tensor(v) for k, v in f32.items()}, ctx)
    assert isinstance(gt.poses, torch.Tensor) and gt.poses.dtype == torch.float32
    out = REP.encode(gt, ctx)
    assert all(isinstance(v, torch.Tensor) and v.dtype == torch.float32 for v in out.values())


# ---------------------------------------------------------------------------- encode errors
def test_encode_rejects_unrepresentable_grasps_by_index():
    ctx = tabletop_context()
    g = random_tabletop_grasps(5, np.random.default_rng(1), ctx)
    poses = np.array(g.poses)
    flip = np.diag([1.0, -1.0, -1.0, 1.0])  # 180 deg about x: approach now points up
    poses[1] = poses[1] @ flip
    # index 3: closing axis along the platform normal, approach horizontal-down mix is irrelevant
    R = np.column_stack([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])
    poses[3, :3, :3] = R
    bad = replace(g, poses=poses, contacts=None)
    with pytest.raises(UnrepresentableGraspError, match=r"approach.*\[1, 3\].*closing axis.*\[3\]"):
        REP.encode(bad, ctx)
    np.testing.assert_array_equal(REP.representable_mask(bad, ctx), [True, False, True, False, True])
    ok = bad.subset(np.asarray(REP.representable_mask(bad, ctx)))
    assert REP.encode(ok, ctx)["phi"].shape == (3,)


def test_encode_rejects_contact_behind_camera():
    ctx = down_context()
    g = REP.decode(fields_of((1.0, 0.0, 0.0), [math.pi / 2, math.pi / 2]), ctx)
    poses = np.array(g.poses)
    poses[1, 2, 3] += 1.5  # contacts at z = 1.6 in the base frame: above the camera at z = 1
    moved = replace(g, poses=poses, contacts=None)
    with pytest.raises(UnrepresentableGraspError, match=r"camera.*\[1\]"):
        REP.encode(moved, ctx)
    mask = REP.representable_mask(moved.torch(), ctx)
    assert isinstance(mask, torch.Tensor) and mask.tolist() == [True, False]


def test_encode_input_checks():
    ctx = down_context()
    with pytest.raises(FieldError):
        REP.encode(good_fields(), ctx)
    g = replace(REP.decode(good_fields(), ctx), frame="object")
    with pytest.raises(graspkit.FrameError):
        REP.encode(g, ctx)


def test_encode_returns_fresh_arrays():
    ctx = down_context()
    cam = ctx.grasps_in(REP.decode(good_fields(), ctx), "camera", "test")
    before = np.array(cam.poses)
    out = REP.encode(cam, ctx)
    out["n_x"][:] = 0.0
    out["w"][:] = 0.0
    np.testing.assert_array_equal(cam.poses, before)


# ---------------------------------------------------------------------------- registry
def test_registry_lookup():
    assert "monograsp" in graspkit.list_representations()
    rep = graspkit.get_representation("monograsp")
    assert isinstance(rep, MonoGraspRepresentation) and isinstance(rep, Representation)
    strict = graspkit.get_representation("monograsp", min_sin=0.05)
    assert strict.min_sin == 0.05
    comp = graspkit.get_registry().get("representation", "monograsp")
    assert comp.distribution == "graspkit-monograsp"


def test_registry_in_process_plugin_module():
    from graspkit.registry import Registry
    from graspkit_monograsp import plugin

    reg = Registry(autoload=False)
    with reg.plugin(plugin, "monograsp-test"):
        assert isinstance(reg.create("representation", "monograsp"), MonoGraspRepresentation)
    assert "monograsp" not in reg.names("representation")


def test_decoded_set_is_a_valid_graspset():
    g = REP.decode(good_fields(), down_context())
    assert isinstance(g, GraspSet)
    np.testing.assert_allclose(np.linalg.det(g.rotations), 1.0, atol=1e-12)


# ---------------------------------------------------------------------------- camera side
def test_camera_side_hand_worked():
    """Camera at (0, -0.5, 0.1) looking along +y (x_cam = +x, y_cam = -z of the base). A closing axis
    along +x: u = n = +z, v = n_x x u = -y, n_z = alpha v - beta u. The camera looks along +y, so the
    camera-side approach has alpha = cos(phi) <= 0: phi = 60 deg becomes 120 deg (approach
    (0, sin 30, -cos 30)); 120 deg and the top-down 90 deg stay."""
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = (1, 0, 0), (0, 0, -1), (0, 1, 0), (0, -0.5, 0.1)
    K = CameraIntrinsics(fx=500.0, fy=500.0, cx=160.0, cy=120.0, width=320, height=240)
    ctx = CodecContext(intrinsics=K, T_base_from_cam=T)
    f = fields_of((1.0, 0.0, 0.0), np.deg2rad([60.0, 120.0, 90.0]), d=0.5)
    out = REP.camera_side(f, ctx)
    np.testing.assert_allclose(np.rad2deg(out["phi"]), [120.0, 120.0, 90.0], atol=1e-12)
    np.testing.assert_allclose(REP.decode(out, ctx).approach[0], [0.0, 0.5, -SQ3 / 2], atol=1e-12)
    np.testing.assert_array_equal(out["n_x"], f["n_x"])
    with pytest.raises(ContextError):
        REP.camera_side(f, CodecContext(intrinsics=K))


# ---------------------------------------------------------------------------- ray side
def _side_context():
    """The camera of test_camera_side_hand_worked: at (0, -0.5, 0.1), x_cam = +x, y_cam = -z,
    z_cam = +y of the base."""
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = (1, 0, 0), (0, 0, -1), (0, 1, 0), (0, -0.5, 0.1)
    K = CameraIntrinsics(fx=500.0, fy=500.0, cx=160.0, cy=120.0, width=320, height=240)
    return CodecContext(intrinsics=K, T_base_from_cam=T)


def test_ray_side_hand_worked():
    """Closing axis +x (u = +z, v = -y, n_z = (0, -alpha, -beta)). A keypoint 250 px below the
    principal point sees along r = K^-1 (u, v, 1) = (0, 0.5, 1) (camera) = (0, 1, -0.5) (base), so
    n_z . r = -alpha + beta / 2: phi = 60 deg (alpha = 1/2, beta = sqrt(3)/2) gives -0.067 and its
    mirror 120 deg gives 0.933, so 60 deg stays and 120 deg becomes 60 deg. 250 px above the
    principal point, r = (0, 1, 0.5) (base) and n_z . r = -alpha - beta / 2: 0.067 for 120 deg
    against -0.933 for 60 deg, the other way round. A top-down 90 deg is a tie and stays."""
    ctx = _side_context()
    phi = np.deg2rad([60.0, 120.0, 90.0])
    below = REP.ray_side(fields_of((1.0, 0.0, 0.0), phi, p=(160.0, 370.0), d=0.5), ctx)
    np.testing.assert_allclose(np.rad2deg(below["phi"]), [60.0, 60.0, 90.0], atol=1e-12)
    above = REP.ray_side(fields_of((1.0, 0.0, 0.0), phi, p=(160.0, -130.0), d=0.5), ctx)
    np.testing.assert_allclose(np.rad2deg(above["phi"]), [120.0, 120.0, 90.0], atol=1e-12)
    z = REP.decode(below, ctx).approach[0]
    np.testing.assert_allclose(z @ np.array([0.0, 1.0, -0.5]), -0.5 + SQ3 / 4, atol=1e-12)
    with pytest.raises(ContextError):
        REP.ray_side(fields_of((1.0, 0.0, 0.0), phi), CodecContext(intrinsics=ctx.intrinsics))


def test_ray_side_keeps_the_member_most_perpendicular_to_the_ray():
    """Against decoding both members: the kept one has the smaller |n_z . r| (r the unit viewing
    ray through p, base frame); idempotent; the other fields unchanged."""
    ctx = tabletop_context(width=96, height=64)
    g = random_tabletop_grasps(64, np.random.default_rng(11), ctx)
    f = REP.encode(g, ctx)
    out = REP.ray_side(f, ctx)
    mirror = {**f, "phi": math.pi - f["phi"]}
    K = ctx.intrinsics
    r = np.stack([(f["p"][:, 0] - K.cx) / K.fx, (f["p"][:, 1] - K.cy) / K.fy, np.ones(len(g))], axis=-1)
    r = r @ np.asarray(ctx.T_base_from_cam)[:3, :3].T
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    a, b = (np.abs(np.sum(REP.decode(x, ctx).approach * r, axis=-1)) for x in (f, mirror))
    got = np.abs(np.sum(REP.decode(out, ctx).approach * r, axis=-1))
    np.testing.assert_allclose(got, np.minimum(a, b), atol=1e-9)
    assert (~np.isclose(out["phi"], f["phi"])).any() and np.isclose(out["phi"], f["phi"]).any()
    np.testing.assert_allclose(REP.ray_side(out, ctx)["phi"], out["phi"], atol=1e-12)
    for k in ("n_x", "p", "d", "w"):
        np.testing.assert_array_equal(out[k], f[k])

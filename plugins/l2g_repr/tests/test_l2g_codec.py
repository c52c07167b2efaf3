"""L2G codec: hand-worked examples, conventions, bad input, registry."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import graspkit
from graspkit import CodecContext, GraspSet, Representation, se3
from graspkit.core.errors import (
    ContextError,
    DegenerateGraspError,
    FieldError,
    InfeasibleAngleError,
    NonFiniteError,
    ShapeError,
    UnrepresentableGraspError,
    WidthError,
)
from graspkit.registry import Registry
from graspkit.testing import random_tabletop_grasps, tabletop_context
from graspkit_l2g import L2GRepresentation, l2g_axes, l2g_phi_to_monograsp_cos
from graspkit_l2g import plugin as l2g_plugin
from graspkit_l2g.reference import decode_reference, encode_reference

REP = L2GRepresentation()
CTX = CodecContext()  # up = +z, Panda gripper (contact_depth 0.1034)
S3 = math.sqrt(3.0)


def fields(P1, P2, phi, dtype=np.float64):
    return {
        "P1": np.asarray(P1, dtype=dtype).reshape(-1, 3),
        "P2": np.asarray(P2, dtype=dtype).reshape(-1, 3),
        "phi": np.asarray(phi, dtype=dtype).reshape(-1),
    }


def pose(x, y, z, t):
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, t
    return T


# ---------------------------------------------------------------------------- hand-worked examples
class TestHandWorked:
    # Horizontal contact axis: P1 = (0.02, 0, 0.1), P2 = (-0.02, 0, 0.1), up = z.
    #   centre = (0, 0, 0.1); X = normalize(P1 - centre) = (1, 0, 0); X_z = 0 <= 0 so X = (-1, 0, 0).
    #   tY = z x X = (0*0 - 1*0, 1*(-1) - 0*0, 0*0 - 0*(-1)) = (0, -1, 0).
    #   tZ = X x tY = (0*0 - 0*(-1), 0*0 - (-1)*0, (-1)(-1) - 0*0) = (0, 0, 1).
    #   closing x = normalize(P2 - P1) = (-1, 0, 0); width 0.04.
    P1 = (0.02, 0.0, 0.1)
    P2 = (-0.02, 0.0, 0.1)

    def test_axes(self):
        axes = l2g_axes(np.array([self.P1]), np.array([self.P2]), np.array([0.0, 0.0, 1.0]))
        np.testing.assert_array_equal(axes.X, [[-1.0, 0.0, 0.0]])
        np.testing.assert_array_equal(axes.tY, [[0.0, -1.0, 0.0]])
        np.testing.assert_array_equal(axes.tZ, [[0.0, 0.0, 1.0]])
        np.testing.assert_allclose(axes.tilt, [1.0])

    def test_top_down(self):
        # phi = pi/2: Z = tZ = (0, 0, 1); approach a = -Z = (0, 0, -1);
        # y = a x x = (0,0,-1) x (-1,0,0) = (0*0 - (-1)*0, (-1)(-1) - 0*0, 0) = (0, 1, 0);
        # t = centre - 0.1034 a = (0, 0, 0.2034).
        g = REP.decode(fields(self.P1, self.P2, math.pi / 2), CTX)
        want = pose((-1, 0, 0), (0, 1, 0), (0, 0, -1), (0, 0, 0.2034))
        np.testing.assert_allclose(g.poses[0], want, atol=1e-15)
        np.testing.assert_allclose(g.widths, [0.04], atol=1e-16)
        assert g.frame == "base" and g.gripper == CTX.gripper
        np.testing.assert_array_equal(g.contacts, [[self.P1, self.P2]])
        np.testing.assert_allclose(g.contact_points(), g.contacts, atol=1e-15)

    def test_horizontal(self):
        # phi = 0: Z = tY = (0, -1, 0); approach a = (0, 1, 0);
        # y = a x x = (0,1,0) x (-1,0,0) = (1*0 - 0*0, 0*(-1) - 0*0, 0*0 - 1*(-1)) = (0, 0, 1);
        # t = (0, 0, 0.1) - 0.1034 (0, 1, 0) = (0, -0.1034, 0.1).
        g = REP.decode(fields(self.P1, self.P2, 0.0), CTX)
        want = pose((-1, 0, 0), (0, 0, 1), (0, 1, 0), (0, -0.1034, 0.1))
        np.testing.assert_allclose(g.poses[0], want, atol=1e-15)
        # phi = pi: Z = -tY, the opposite horizontal approach a = (0, -1, 0).
        g = REP.decode(fields(self.P1, self.P2, math.pi), CTX)
        np.testing.assert_allclose(g.approach, [[0.0, -1.0, 0.0]], atol=1e-15)

    def test_tilted(self):
        # P1 = (0.03, 0, 0.14), P2 = (-0.01, 0, 0.11): P1 - P2 = (0.04, 0, 0.03), width 0.05.
        #   X = (0.8, 0, 0.6), X_z > 0 so kept; tY = z x X = (0, 0.8, 0) -> (0, 1, 0);
        #   tZ = X x tY = (0*0 - 0.6*1, 0.6*0 - 0.8*0, 0.8*1 - 0*0) = (-0.6, 0, 0.8) (tZ_z = sqrt(1 - 0.36)).
        # phi = pi/3: Z = 0.5 tY + (sqrt3/2) tZ = (-0.3 sqrt3, 0.5, 0.4 sqrt3); a = -Z;
        #   x = (P2 - P1)/0.05 = (-0.8, 0, -0.6) = -X;  y = a x x = Z x X
        #     = (0.5*0.6 - 0.4sqrt3*0, 0.4sqrt3*0.8 - (-0.3sqrt3)*0.6, -0.3sqrt3*0 - 0.5*0.8) = (0.3, 0.5 sqrt3, -0.4);
        #   centre = (0.01, 0, 0.125); t = centre + 0.1034 Z = (0.01 - 0.03102 sqrt3, 0.0517, 0.125 + 0.04136 sqrt3).
        f = fields((0.03, 0.0, 0.14), (-0.01, 0.0, 0.11), math.pi / 3)
        g = REP.decode(f, CTX)
        Z = np.array([-0.3 * S3, 0.5, 0.4 * S3])
        want = pose((-0.8, 0, -0.6), (0.3, 0.5 * S3, -0.4), -Z, (0.01 - 0.03102 * S3, 0.0517, 0.125 + 0.04136 * S3))
        np.testing.assert_allclose(g.poses[0], want, atol=1e-15)
        np.testing.assert_allclose(g.widths, [0.05], atol=1e-16)
        # MonoGraspNet: cos(phi_mono) = y . up = -0.4 = -s sqrt(1 - 0.36) cos(pi/3), s = +1 ((P1 - P2)_z > 0).
        np.testing.assert_allclose(l2g_phi_to_monograsp_cos(f["phi"], f["P1"], f["P2"], [0, 0, 1]), [-0.4], atol=1e-15)
        # And back: encode gives the same contacts and phi.
        back = REP.encode(g, CTX)
        for k in f:
            np.testing.assert_allclose(back[k], f[k], atol=1e-15)

    def test_swapped_contacts_give_finger_swapped_twin(self):
        # P1 <-> P2 of the tilted case: X = normalize(P1 - P2) = (-0.8, 0, -0.6), X_z < 0 so X = (0.8, 0, 0.6),
        # the same X, tY, tZ, Z: the same approach, but x = (0.8, 0, 0.6) and y = (-0.3, -0.5 sqrt3, 0.4).
        a = REP.decode(fields((0.03, 0.0, 0.14), (-0.01, 0.0, 0.11), math.pi / 3), CTX)
        b = REP.decode(fields((-0.01, 0.0, 0.11), (0.03, 0.0, 0.14), math.pi / 3), CTX)
        np.testing.assert_allclose(b.poses, a.swap_fingers().poses, atol=1e-15)
        np.testing.assert_allclose(b.rotations[0, :, 1], [-0.3, -0.5 * S3, 0.4], atol=1e-15)

    def test_swapped_horizontal_axis_mirrors_phi(self):
        # L2G's flip rule "X_z <= 0" negates X for *both* orders of a horizontal pair, so swapping the
        # contacts flips tY: swapped contacts with phi = 0 give approach (0, -1, 0) (tY = z x (1,0,0) = (0,1,0),
        # a = -tY), the approach of the original order at phi = pi.
        b = REP.decode(fields(self.P2, self.P1, 0.0), CTX)
        np.testing.assert_allclose(b.approach, [[0.0, -1.0, 0.0]], atol=1e-15)
        a = REP.decode(fields(self.P1, self.P2, math.pi), CTX)
        np.testing.assert_allclose(b.poses, a.swap_fingers().poses, atol=1e-15)

    def test_phi_convention_top_down_and_horizontal(self):
        # phi = pi/2: a = -tZ = -(up - X_z X) / sqrt(1 - X_z^2), the most downward approach perpendicular to
        # the contact axis (straight down when that axis is horizontal); phi in {0, pi}: horizontal approach.
        rng = np.random.default_rng(3)
        d = rng.normal(size=(20, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        P1 = rng.uniform(-0.1, 0.1, size=(20, 3))
        P2 = P1 - 0.05 * d  # P1 - P2 = 0.05 d, so X = +-d
        up = np.array([0.0, 0.0, 1.0])
        tZ = up - d[:, 2:] * d
        tZ /= np.linalg.norm(tZ, axis=1, keepdims=True)
        down = REP.decode({"P1": P1, "P2": P2, "phi": np.full(20, math.pi / 2)}, CTX)
        np.testing.assert_allclose(down.approach, -tZ, atol=1e-12)
        d[:, 2] = 0.0
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        flat_axis = REP.decode({"P1": P1, "P2": P1 - 0.05 * d, "phi": np.full(20, math.pi / 2)}, CTX)
        np.testing.assert_allclose(flat_axis.approach, np.tile(-up, (20, 1)), atol=1e-12)
        for phi in (0.0, math.pi):
            flat = REP.decode({"P1": P1, "P2": P2, "phi": np.full(20, phi)}, CTX)
            np.testing.assert_allclose(flat.approach[:, 2], 0.0, atol=1e-12)
        # a . up = -sin(phi) sqrt(1 - X_z^2): never upwards.
        phi = rng.uniform(0, math.pi, size=20)
        g = REP.decode({"P1": P1, "P2": P2, "phi": phi}, CTX)
        Xz = (P1 - P2)[:, 2] / 0.05
        np.testing.assert_allclose(g.approach[:, 2], -np.sin(phi) * np.sqrt(1 - Xz**2), atol=1e-12)

    def test_reference_matches_hand_example(self):
        f = fields((0.03, 0.0, 0.14), (-0.01, 0.0, 0.11), math.pi / 3)
        np.testing.assert_allclose(decode_reference(f, CTX).poses, REP.decode(f, CTX).poses, atol=1e-15)


# ---------------------------------------------------------------------------- conventions
class TestConventions:
    def test_spec(self):
        assert REP.name == "l2g" and REP.output_frame == "base"
        assert REP.field_names == ("P1", "P2", "phi")
        spec = {f.name: f for f in REP.fields}
        assert (spec["P1"].shape, spec["P1"].units, spec["P1"].frame) == ((3,), "m", "base")
        assert (spec["P2"].shape, spec["P2"].units, spec["P2"].frame) == ((3,), "m", "base")
        assert (spec["phi"].shape, spec["phi"].units) == ((), "rad")
        assert isinstance(REP, Representation)

    def test_encode_contacts_are_canonical_P1_P2(self):
        ctx = tabletop_context()
        g = random_tabletop_grasps(6, np.random.default_rng(0), ctx)
        f = REP.encode(g, ctx)
        c = g.contact_points(ctx.gripper)
        np.testing.assert_allclose(f["P1"], c[:, 0], atol=1e-15)
        np.testing.assert_allclose(f["P2"], c[:, 1], atol=1e-15)
        assert np.all((f["phi"] >= 0) & (f["phi"] <= math.pi))

    def test_monograsp_relation(self):
        # |cos phi_mono| = sqrt(1 - X_z^2) |cos phi_L2G| with cos phi_mono = (canonical y in base) . up;
        # the signed form is -s sqrt(1 - X_z^2) cos phi_L2G.
        ctx = tabletop_context()
        g = random_tabletop_grasps(40, np.random.default_rng(1), ctx)
        f = REP.encode(g, ctx)
        up = np.array([0.0, 0.0, 1.0])
        cos_mono = g.rotations[:, :, 1] @ up
        Xz = np.abs((f["P1"] - f["P2"]) @ up) / np.linalg.norm(f["P1"] - f["P2"], axis=1)
        np.testing.assert_allclose(np.abs(cos_mono), np.sqrt(1 - Xz**2) * np.abs(np.cos(f["phi"])), atol=1e-12)
        np.testing.assert_allclose(l2g_phi_to_monograsp_cos(f["phi"], f["P1"], f["P2"], up), cos_mono, atol=1e-12)
        # The two angles really differ (not a relabelling) wherever the contact axis is tilted.
        assert np.abs(np.abs(cos_mono) - np.abs(np.cos(f["phi"]))).max() > 0.05

    def test_platform_normal_is_used(self):
        # Rotating the world by Q and the platform normal with it rotates P1, P2 and keeps phi.
        ctx = tabletop_context()
        g = random_tabletop_grasps(10, np.random.default_rng(2), ctx)
        Q = se3.random_rotmat(1, np.random.default_rng(7))[0]
        T = np.eye(4)
        T[:3, :3] = Q
        ctx_q = CodecContext(platform_normal=Q[:, 2])
        f = REP.encode(g, ctx)
        fq = REP.encode(g.transformed(T, "base"), ctx_q)
        np.testing.assert_allclose(fq["P1"], f["P1"] @ Q.T, atol=1e-12)
        np.testing.assert_allclose(fq["P2"], f["P2"] @ Q.T, atol=1e-12)
        np.testing.assert_allclose(fq["phi"], f["phi"], atol=1e-12)
        np.testing.assert_allclose(REP.decode(fq, ctx_q).poses, T @ g.poses, atol=1e-12)

    def test_gripper_contact_depth_is_a_parameter(self):
        from graspkit import ParallelJawGripper

        ctx = CodecContext(gripper=ParallelJawGripper(contact_depth=0.09, fingertip_depth=0.1))
        g = REP.decode(fields(TestHandWorked.P1, TestHandWorked.P2, math.pi / 2), ctx)
        np.testing.assert_allclose(g.translations, [[0.0, 0.0, 0.19]], atol=1e-15)

    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    def test_numpy_dtype_kept(self, dtype):
        g = REP.decode(fields((0.03, 0.0, 0.14), (-0.01, 0.0, 0.11), 1.0, dtype=dtype), CTX)
        assert g.poses.dtype == dtype and g.widths.dtype == dtype
        f = REP.encode(g, CTX)
        assert all(v.dtype == dtype for v in f.values())
        assert f["P1"].shape == (1, 3) and f["phi"].shape == (1,)

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_torch_dtype_kept(self, dtype):
        f = {k: torch.as_tensor(v, dtype=dtype) for k, v in fields((0.03, 0.0, 0.14), (-0.01, 0.0, 0.11), 1.0).items()}
        g = REP.decode(f, CTX)
        assert isinstance(g.poses, torch.Tensor) and g.poses.dtype == dtype
        back = REP.encode(g, CTX)
        assert all(isinstance(v, torch.Tensor) and v.dtype == dtype for v in back.values())

    def test_float32_pi_is_in_range(self):
        # float32(pi) > pi in real numbers; it must still count as inside [0, pi].
        ctx = CodecContext(angle_policy="raise")
        f = fields((0.03, 0.0, 0.14), (-0.01, 0.0, 0.11), np.pi, dtype=np.float32)
        REP.decode(f, ctx)
        REP.decode({k: torch.as_tensor(v) for k, v in f.items()}, ctx)


# ---------------------------------------------------------------------------- bad input
class TestBadInput:
    GOOD = fields([(0.03, 0.0, 0.14), (0.0, 0.0, 0.1)], [(-0.01, 0.0, 0.11), (0.0, 0.04, 0.1)], [1.0, 2.0])

    def test_missing_and_unknown_fields(self):
        with pytest.raises(FieldError, match="missing \\['phi'\\]"):
            REP.decode({"P1": self.GOOD["P1"], "P2": self.GOOD["P2"]}, CTX)
        with pytest.raises(FieldError, match="unknown \\['width'\\]"):
            REP.decode({**self.GOOD, "width": np.ones(2)}, CTX)
        with pytest.raises(FieldError):
            REP.decode([1, 2, 3], CTX)

    def test_shapes(self):
        with pytest.raises(ShapeError, match=r"l2g\.P1"):
            REP.decode({**self.GOOD, "P1": np.zeros((2, 2))}, CTX)
        with pytest.raises(ShapeError, match=r"l2g\.phi"):
            REP.decode({**self.GOOD, "phi": np.zeros((2, 1))}, CTX)
        with pytest.raises(ShapeError, match=r"l2g\.P2.*has 1 grasps"):
            REP.decode({**self.GOOD, "P2": self.GOOD["P2"][:1]}, CTX)

    def test_nan(self):
        bad = {k: v.copy() for k, v in self.GOOD.items()}
        bad["P2"][1, 0] = np.nan
        with pytest.raises(NonFiniteError, match=r"l2g\.P2.*\[1\]"):
            REP.decode(bad, CTX)
        bad = {k: v.copy() for k, v in self.GOOD.items()}
        bad["phi"][0] = np.inf
        with pytest.raises(NonFiniteError, match=r"l2g\.phi.*\[0\]"):
            REP.decode(bad, CTX)

    @pytest.mark.parametrize("bad_phi, clipped", [(-0.3, 0.0), (math.pi + 0.2, math.pi)])
    def test_phi_out_of_range(self, bad_phi, clipped):
        f = {**self.GOOD, "phi": np.array([1.0, bad_phi])}
        with pytest.raises(InfeasibleAngleError, match=r"outside \[0, pi\] at indices \[1\]"):
            REP.decode(f, CodecContext(angle_policy="raise"))
        got = REP.decode(f, CodecContext(angle_policy="clamp"))
        want = REP.decode({**self.GOOD, "phi": np.array([1.0, clipped])}, CTX)
        np.testing.assert_array_equal(got.poses, want.poses)
        got_t = REP.decode({k: torch.as_tensor(v) for k, v in f.items()}, CodecContext(angle_policy="clamp"))
        np.testing.assert_allclose(got_t.poses.numpy(), want.poses, atol=1e-15)
        ref = decode_reference(f, CodecContext(angle_policy="clamp"))
        np.testing.assert_allclose(ref.poses, want.poses, atol=1e-15)
        with pytest.raises(InfeasibleAngleError):
            decode_reference(f, CodecContext(angle_policy="raise"))

    def test_zero_width(self):
        f = {**self.GOOD, "P2": np.array([[-0.01, 0.0, 0.11], [0.0, 0.0, 0.1]])}
        with pytest.raises(DegenerateGraspError, match=r"zero width.*at indices \[1\]"):
            REP.decode(f, CTX)
        with pytest.raises(DegenerateGraspError):
            decode_reference(f, CTX)

    def test_contact_axis_parallel_to_up(self):
        f = {**self.GOOD, "P2": np.array([[0.03, 0.0, 0.10], [0.0, 0.04, 0.1]])}  # grasp 0: P1 - P2 = (0, 0, 0.04)
        with pytest.raises(DegenerateGraspError, match=r"parallel to the platform normal.*at indices \[0\]"):
            REP.decode(f, CTX)
        with pytest.raises(DegenerateGraspError):
            decode_reference(f, CTX)
        # Just outside the tolerance it decodes, with a unit-norm tY.
        f["P2"][0] = (0.03 + 1e-6, 0.0, 0.10)
        assert np.isfinite(REP.decode(f, CTX).poses).all()

    def test_width_above_gripper_max(self):
        f = {**self.GOOD, "P2": np.array([[-0.07, 0.0, 0.11], [0.0, 0.04, 0.1]])}
        with pytest.raises(WidthError, match=r"indices \[0\]"):
            REP.decode(f, CTX)

    def test_upward_approach_unrepresentable(self):
        ctx = tabletop_context()
        g = random_tabletop_grasps(6, np.random.default_rng(4), ctx)
        # Rotating by pi about the closing axis turns the approach upwards (a . up >= 0.05), keeps P1 -> P2.
        flip = np.diag([1.0, -1.0, -1.0, 1.0])
        poses = g.poses.copy()
        poses[[1, 4]] = poses[[1, 4]] @ flip
        # keep the contacts: move the origin so the contact centre stays put
        poses[[1, 4], :3, 3] = g.centers()[[1, 4]] - ctx.gripper.contact_depth * poses[[1, 4], :3, 2]
        mixed = GraspSet(poses=poses, widths=g.widths, frame="base", gripper=ctx.gripper)
        np.testing.assert_allclose(mixed.contact_points(), g.contact_points(), atol=1e-15)
        with pytest.raises(
            UnrepresentableGraspError, match=r"away from the platform.*indices \[1, 4\].*representable_mask"
        ):
            REP.encode(mixed, ctx)
        with pytest.raises(UnrepresentableGraspError):
            encode_reference(mixed, ctx)
        mask = REP.representable_mask(mixed, ctx)
        np.testing.assert_array_equal(mask, [True, False, True, True, False, True])
        kept = mixed.subset(mask)
        np.testing.assert_allclose(REP.decode(REP.encode(kept, ctx), ctx).poses, kept.poses, atol=1e-12)
        tmask = REP.representable_mask(mixed.torch(), ctx)
        assert isinstance(tmask, torch.Tensor) and tmask.tolist() == mask.tolist()

    def test_tiny_upward_tilt_is_clamped(self):
        # Horizontal approach a = (0, cos e, sin e) with closing x = (1, 0, 0): X = (1, 0, 0) (X_z = 0 -> negated
        # from -x), tY = (0, 1, 0), tZ = (0, 0, 1), Z = -a, so sin(phi) = -sin(e), cos(phi) = -cos(e).
        def grasp(e):
            a = np.array([0.0, math.cos(e), math.sin(e)])
            x = np.array([1.0, 0.0, 0.0])
            return GraspSet(poses=pose(x, np.cross(a, x), a, (0, 0, 0.1))[None], widths=[0.04], frame="base")

        f = REP.encode(grasp(1e-10), CTX)  # |sin| < tol 1e-8: clamped to 0 -> phi = atan2(0, -1) = pi
        assert f["phi"][0] == math.pi
        assert encode_reference(grasp(1e-10), CTX)["phi"][0] == math.pi
        np.testing.assert_allclose(REP.decode(f, CTX).poses, grasp(1e-10).poses, atol=1e-9)
        with pytest.raises(UnrepresentableGraspError, match=r"indices \[0\]"):
            REP.encode(grasp(1e-6), CTX)
        assert not REP.representable_mask(grasp(1e-6), CTX)[0]

    def test_encode_closing_parallel_to_up(self):
        x = np.array([0.0, 0.0, 1.0])
        a = np.array([1.0, 0.0, 0.0])
        g = GraspSet(poses=pose(x, np.cross(a, x), a, (0, 0, 0.1))[None], widths=[0.04], frame="base")
        with pytest.raises(UnrepresentableGraspError, match="parallel to the platform normal"):
            REP.encode(g, CTX)
        assert not REP.representable_mask(g, CTX)[0]

    def test_encode_zero_width(self):
        g = GraspSet(poses=pose((1, 0, 0), (0, -1, 0), (0, 0, -1), (0, 0, 0.2))[None], widths=[0.0], frame="base")
        with pytest.raises(UnrepresentableGraspError, match="zero width"):
            REP.encode(g, CTX)
        assert not REP.representable_mask(g, CTX)[0]

    def test_camera_frame_needs_T_base_from_cam(self):
        ctx = tabletop_context()
        g = random_tabletop_grasps(2, np.random.default_rng(5), ctx, frame="camera")
        with pytest.raises(ContextError, match="T_base_from_cam"):
            REP.encode(g, CTX)


# ---------------------------------------------------------------------------- registry
class TestRegistry:
    def test_get_representation(self):
        rep = graspkit.get_representation("l2g")
        assert isinstance(rep, L2GRepresentation)
        assert "l2g" in graspkit.list_representations()
        comp = graspkit.get_registry().get("representation", "l2g")
        assert comp.distribution == "graspkit-l2g"
        assert comp.description.startswith("L2G's grasp representation")

    def test_in_process_registration(self):
        reg = Registry(autoload=False)
        with reg.plugin(l2g_plugin, "l2g-test"):
            assert isinstance(reg.create("representation", "l2g"), L2GRepresentation)
        assert "l2g" not in reg.names("representation")


def test_docstring_examples_run():
    import doctest

    import graspkit_l2g.codec

    assert doctest.testmod(graspkit_l2g.codec).failed == 0

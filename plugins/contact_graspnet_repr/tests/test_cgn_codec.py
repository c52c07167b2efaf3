"""Contact-GraspNet codec: hand-worked examples, orthogonalisation, encode, bad inputs."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import torch

from graspkit import CodecContext, GraspSet, ParallelJawGripper
from graspkit.core.errors import (
    ContextError,
    DegenerateGraspError,
    FieldError,
    FrameError,
    NonFiniteError,
    ShapeError,
    WidthError,
)
from graspkit.testing import random_tabletop_grasps, tabletop_context
from graspkit_contact_graspnet import ContactGraspNetRepresentation
from graspkit_contact_graspnet import codec as codec_module

REP = ContactGraspNetRepresentation()
CTX = CodecContext()  # Panda: contact_depth 0.1034, max_width 0.08


def fields(P1, n_x, n_z, w, dtype=np.float64):
    return {
        "P1": np.asarray(P1, dtype=dtype).reshape(-1, 3),
        "n_x": np.asarray(n_x, dtype=dtype).reshape(-1, 3),
        "n_z": np.asarray(n_z, dtype=dtype).reshape(-1, 3),
        "w": np.asarray(w, dtype=dtype).reshape(-1),
    }


# Example 2 (non-trivial axes), by hand:
#   b = (2, 2, 1)/3, a = (-2, 1, 2)/3: |b| = |a| = 1, a.b = (-4 + 2 + 2)/9 = 0.
#   y = a x b = (a_y b_z - a_z b_y, a_z b_x - a_x b_z, a_x b_y - a_y b_x)
#             = (1/9 - 4/9, 4/9 + 2/9, -4/9 - 2/9) = (-1, 2, -2)/3.
#   P1 = (0.1, -0.05, 0.6), w = 0.06, d = 0.1034 (d/3 = 0.0344666..., 2d/3 = 0.0689333...):
#   t = P1 + 0.03 b - d a
#     = (0.1 + 0.02 + 0.0689333, -0.05 + 0.02 - 0.0344667, 0.6 + 0.01 - 0.0689333)
#     = (0.1889333, -0.0644667, 0.5410667)
#   P2 = P1 + 0.06 b = (0.14, -0.01, 0.62).
B2 = np.array([2.0, 2.0, 1.0]) / 3.0
A2 = np.array([-2.0, 1.0, 2.0]) / 3.0
Y2 = np.array([-1.0, 2.0, -2.0]) / 3.0
P1_2 = np.array([0.1, -0.05, 0.6])
T2 = np.array([0.1 + 0.02 + 2 * 0.1034 / 3, -0.05 + 0.02 - 0.1034 / 3, 0.6 + 0.01 - 2 * 0.1034 / 3])


class TestHandWorked:
    def test_identity_axes(self):
        # P1 = (0, 0, 0.5), b = +x, a = +z, w = 0.04, d = 0.1034:
        # R = [b | a x b | a] = [x | z x x = y | z] = I;
        # t = P1 + 0.02 b - 0.1034 a = (0.02, 0, 0.5 - 0.1034) = (0.02, 0, 0.3966); P2 = (0.04, 0, 0.5).
        g = REP.decode(fields([0, 0, 0.5], [1, 0, 0], [0, 0, 1], [0.04]), CTX)
        assert g.frame == "camera" and g.gripper == CTX.gripper
        np.testing.assert_allclose(g.rotations[0], np.eye(3), atol=1e-15)
        np.testing.assert_allclose(g.translations[0], [0.02, 0.0, 0.3966], atol=1e-15)
        np.testing.assert_allclose(g.widths, [0.04])
        np.testing.assert_allclose(g.contacts[0], [[0, 0, 0.5], [0.04, 0, 0.5]], atol=1e-15)

    def test_general_axes(self):
        g = REP.decode(fields(P1_2, B2, A2, [0.06]), CTX)
        np.testing.assert_allclose(g.rotations[0], np.stack([B2, Y2, A2], axis=1), atol=1e-15)
        np.testing.assert_allclose(g.translations[0], T2, atol=1e-15)
        np.testing.assert_allclose(g.translations[0], [0.1889333333, -0.0644666667, 0.5410666667], atol=1e-9)
        np.testing.assert_allclose(g.contacts[0], [P1_2, [0.14, -0.01, 0.62]], atol=1e-15)
        # the canonical-frame contacts computed from the pose agree with the fields
        np.testing.assert_allclose(g.contact_points(), g.contacts, atol=1e-15)
        assert np.linalg.det(g.rotations[0]) == pytest.approx(1.0, abs=1e-14)

    def test_contact_depth_comes_from_the_gripper(self):
        # Same as the identity example with a gripper whose contact baseline is 0.09 along +z:
        # t = (0.02, 0, 0.5 - 0.09) = (0.02, 0, 0.41).
        gripper = ParallelJawGripper(name="short", contact_depth=0.09)
        g = REP.decode(fields([0, 0, 0.5], [1, 0, 0], [0, 0, 1], [0.04]), CodecContext(gripper=gripper))
        np.testing.assert_allclose(g.translations[0], [0.02, 0.0, 0.41], atol=1e-15)
        assert g.gripper == gripper

    def test_encode_hand_worked(self):
        # The example-2 pose encodes back to exactly its fields.
        T = np.eye(4)
        T[:3, :3] = np.stack([B2, Y2, A2], axis=1)
        T[:3, 3] = T2
        f = REP.encode(GraspSet(poses=T[None], widths=[0.06], frame="camera"), CTX)
        np.testing.assert_allclose(f["P1"][0], P1_2, atol=1e-15)
        np.testing.assert_allclose(f["n_x"][0], B2, atol=1e-15)
        np.testing.assert_allclose(f["n_z"][0], A2, atol=1e-15)
        np.testing.assert_allclose(f["w"], [0.06])

    def test_float32_and_torch_keep_backend_and_dtype(self):
        g32 = REP.decode(fields(P1_2, B2, A2, [0.06], dtype=np.float32), CTX)
        assert g32.poses.dtype == np.float32
        np.testing.assert_allclose(g32.translations[0], T2, atol=1e-6)
        ft = {k: torch.as_tensor(v) for k, v in fields(P1_2, B2, A2, [0.06]).items()}
        gt = REP.decode(ft, CTX)
        assert isinstance(gt.poses, torch.Tensor) and gt.poses.dtype == torch.float64
        np.testing.assert_allclose(gt.translations[0].numpy(), T2, atol=1e-15)
        et = REP.encode(gt, CTX)
        assert all(isinstance(v, torch.Tensor) for v in et.values())


class TestOrthogonalisation:
    @pytest.mark.parametrize("alpha", [0.5, -0.7, 3.0])
    def test_approach_tilted_towards_the_baseline_is_projected_out(self, alpha):
        # a_in = normalize(a + alpha b) has a.b != 0; a - (a.b) b is parallel to the true a,
        # so the decoded pose is the example-2 pose whatever alpha is.
        a_in = (A2 + alpha * B2) / np.linalg.norm(A2 + alpha * B2)
        assert abs(a_in @ B2) > 0.3
        g = REP.decode(fields(P1_2, B2, a_in, [0.06]), CTX)
        np.testing.assert_allclose(g.rotations[0], np.stack([B2, Y2, A2], axis=1), atol=1e-14)
        np.testing.assert_allclose(g.translations[0], T2, atol=1e-14)

    def test_baseline_is_kept_and_approach_moves(self):
        # b = +x, a_in = (0.6, 0, -0.8): a.b = 0.6, a - 0.6 b = (0, 0, -0.8) -> a = -z;
        # y = a x b = (-z) x x = -y; t = P1 + 0.02 x + d z.
        g = REP.decode(fields([0, 0, 0.5], [1, 0, 0], [0.6, 0, -0.8], [0.04]), CTX)
        np.testing.assert_allclose(g.rotations[0], np.diag([1.0, -1.0, -1.0]), atol=1e-15)
        np.testing.assert_allclose(g.translations[0], [0.02, 0.0, 0.6034], atol=1e-15)
        f = REP.encode(g, CTX)
        np.testing.assert_allclose(f["n_x"][0], [1, 0, 0], atol=1e-15)
        np.testing.assert_allclose(f["n_z"][0], [0, 0, -1], atol=1e-15)

    def test_slightly_non_unit_inputs_are_renormalised(self):
        # within the 1e-3 unit tolerance, scaling n_x or n_z does not change the pose
        g = REP.decode(fields(P1_2, 1.0009 * B2, 0.9992 * A2, [0.06]), CTX)
        np.testing.assert_allclose(g.rotations[0], np.stack([B2, Y2, A2], axis=1), atol=1e-14)
        np.testing.assert_allclose(g.translations[0], T2, atol=1e-14)


class TestEncode:
    def test_p1_comes_from_the_pose_not_from_contacts(self):
        ctx = tabletop_context()
        g = random_tabletop_grasps(4, np.random.default_rng(0), ctx, frame="camera")
        wrong = GraspSet(poses=g.poses, widths=g.widths, frame="camera", contacts=g.contacts[:, ::-1] + 0.3)
        f = REP.encode(wrong, ctx)
        np.testing.assert_allclose(f["P1"], g.contact_points()[:, 0], atol=1e-14)
        np.testing.assert_allclose(f["P1"], g.contacts[:, 0], atol=1e-14)

    def test_base_frame_grasps_are_expressed_in_the_camera(self):
        ctx = tabletop_context()
        gb = random_tabletop_grasps(5, np.random.default_rng(1), ctx, frame="base")
        gc = ctx.grasps_in(gb, "camera", "test")
        fb, fc = REP.encode(gb, ctx), REP.encode(gc, ctx)
        for k in fc:
            np.testing.assert_allclose(fb[k], fc[k], atol=1e-14)
        np.testing.assert_allclose(fb["n_x"], gc.closing, atol=1e-14)

    def test_fields_are_fresh_arrays(self):
        g = random_tabletop_grasps(3, np.random.default_rng(2), tabletop_context(), frame="camera")
        poses_before = g.poses.copy()
        f = REP.encode(g, CTX)
        for v in f.values():
            v[...] = 0.0
        np.testing.assert_array_equal(g.poses, poses_before)
        assert np.all(g.widths > 0)

    def test_encode_differentiable_in_torch(self):
        g = random_tabletop_grasps(2, np.random.default_rng(3), tabletop_context(), frame="camera").torch()
        poses = g.poses.clone().requires_grad_(True)
        gt = GraspSet(poses=poses, widths=g.widths, frame="camera")
        f = REP.encode(gt, CTX)
        (f["P1"].sum() + f["n_x"].sum() + f["n_z"].sum()).backward()
        # dP1/dt = I and dn_x/dR[:, 0] = I: the gradient of the sum is 1 on those entries
        np.testing.assert_allclose(poses.grad[:, :3, 3].numpy(), 1.0)
        assert torch.isfinite(poses.grad).all()


class TestBadInput:
    def good(self):
        return fields(np.stack([P1_2, P1_2]), np.stack([B2, B2]), np.stack([A2, A2]), [0.06, 0.02])

    def test_missing_field(self):
        f = self.good()
        del f["n_z"]
        with pytest.raises(FieldError, match="missing \\['n_z'\\]"):
            REP.decode(f, CTX)

    def test_unknown_field(self):
        f = self.good()
        f["score"] = np.ones(2)
        with pytest.raises(FieldError, match="unknown \\['score'\\]"):
            REP.decode(f, CTX)

    def test_not_a_mapping(self):
        with pytest.raises(FieldError, match="mapping"):
            REP.decode([1, 2, 3], CTX)

    @pytest.mark.parametrize(
        ("name", "value"),
        [("P1", np.zeros((2, 2))), ("n_x", np.zeros(3)), ("w", np.zeros((2, 1))), ("n_z", np.zeros((2, 3, 1)))],
    )
    def test_wrong_shape(self, name, value):
        f = self.good()
        f[name] = value
        with pytest.raises(ShapeError, match=f"contact_graspnet.{name}"):
            REP.decode(f, CTX)

    def test_different_lengths(self):
        f = self.good()
        f["w"] = np.array([0.04])
        with pytest.raises(ShapeError, match=r"contact_graspnet\.w: has 1 grasps"):
            REP.decode(f, CTX)

    @pytest.mark.parametrize("name", ["P1", "n_x", "n_z", "w"])
    def test_nan(self, name):
        f = self.good()
        f[name] = f[name].copy()
        f[name][1] = np.nan
        with pytest.raises(NonFiniteError, match=rf"contact_graspnet.{name}.*\[1\]"):
            REP.decode(f, CTX)

    @pytest.mark.parametrize(("name", "scale"), [("n_x", 1.01), ("n_z", 0.5), ("n_x", 0.0)])
    def test_non_unit_vector(self, name, scale):
        f = self.good()
        f[name] = f[name].copy()
        f[name][1] *= scale
        with pytest.raises(FieldError, match=rf"contact_graspnet.{name}: not a unit vector.*\[1\]"):
            REP.decode(f, CTX)

    @pytest.mark.parametrize("sign", [1.0, -1.0])
    def test_parallel_approach_and_baseline(self, sign):
        f = self.good()
        f["n_z"] = f["n_z"].copy()
        f["n_z"][1] = sign * B2
        with pytest.raises(DegenerateGraspError, match=r"parallel.*\[1\]"):
            REP.decode(f, CTX)

    def test_near_parallel_threshold(self):
        # sin(angle) = 5e-4 < 1e-3 -> degenerate; 2e-3 decodes; the threshold is configurable
        def tilted(s):
            return np.sqrt(1 - s * s) * B2 + s * A2

        with pytest.raises(DegenerateGraspError):
            REP.decode(fields(P1_2, B2, tilted(5e-4), [0.06]), CTX)
        g = REP.decode(fields(P1_2, B2, tilted(2e-3), [0.06]), CTX)
        np.testing.assert_allclose(g.approach[0], A2, atol=1e-12)
        ContactGraspNetRepresentation(min_sin_angle=1e-4).decode(fields(P1_2, B2, tilted(5e-4), [0.06]), CTX)

    def test_width_over_max(self):
        f = self.good()
        f["w"] = np.array([0.06, 0.0801])
        with pytest.raises(WidthError, match=r"contact_graspnet.w: above .* 0.08 m at indices \[1\]"):
            REP.decode(f, CTX)
        # the bound is the context gripper's
        wide = ParallelJawGripper(name="wide", max_width=0.1)
        assert len(REP.decode(f, CodecContext(gripper=wide))) == 2

    def test_negative_width(self):
        f = self.good()
        f["w"] = np.array([-1e-3, 0.02])
        with pytest.raises(WidthError, match=r"negative width at indices \[0\]"):
            REP.decode(f, CTX)

    def test_encode_width_over_context_gripper_max(self):
        wide = ParallelJawGripper(name="wide", max_width=0.1)
        g = REP.decode(fields(P1_2, B2, A2, [0.09]), CodecContext(gripper=wide))
        plain = GraspSet(poses=g.poses, widths=g.widths, frame="camera")
        with pytest.raises(WidthError, match="above"):
            REP.encode(plain, CTX)

    def test_encode_gripper_mismatch(self):
        wide = ParallelJawGripper(name="wide", max_width=0.1)
        g = REP.decode(fields(P1_2, B2, A2, [0.05]), CodecContext(gripper=wide))
        with pytest.raises(ContextError, match="gripper"):
            REP.encode(g, CTX)

    def test_base_frame_without_camera_pose(self):
        g = random_tabletop_grasps(2, np.random.default_rng(4), tabletop_context(), frame="base")
        with pytest.raises(ContextError, match="contact_graspnet: needs T_base_from_cam"):
            REP.encode(g, CodecContext())

    def test_unknown_frame(self):
        g = GraspSet(poses=np.eye(4)[None], widths=[0.04], frame="object")
        with pytest.raises(FrameError, match="object"):
            REP.encode(g, tabletop_context())

    def test_bad_options(self):
        with pytest.raises(ContextError):
            ContactGraspNetRepresentation(min_sin_angle=0.0)
        with pytest.raises(ContextError):
            ContactGraspNetRepresentation(unit_tol=-1.0)


def test_field_specs():
    specs = {f.name: f for f in REP.fields}
    assert list(specs) == ["P1", "n_x", "n_z", "w"]
    assert (specs["P1"].shape, specs["P1"].units, specs["P1"].frame) == ((3,), "m", "camera")
    assert (specs["n_x"].shape, specs["n_x"].units, specs["n_x"].frame) == ((3,), "1", "camera")
    assert (specs["n_z"].shape, specs["n_z"].units, specs["n_z"].frame) == ((3,), "1", "camera")
    assert (specs["w"].shape, specs["w"].units) == ((), "m")
    assert REP.name == "contact_graspnet" and REP.output_frame == "camera"


def test_codec_does_not_import_torch():
    tree = ast.parse(Path(codec_module.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module.split(".")[0])
    assert "torch" not in imported

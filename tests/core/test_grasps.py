"""graspkit.core.grasps: GraspSet validation (typed errors with the offending index), derived
quantities, transforms, the finger-swap symmetry, grasp_pose_errors, subset / concatenate and
backend conversions."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core import se3
from graspkit.core.errors import FrameError, NonFiniteError, NotARotationError, ShapeError, WidthError
from graspkit.core.grasps import GraspSet, grasp_pose_errors
from graspkit.core.gripper import ParallelJawGripper
from graspkit.testing import random_tabletop_grasps, tabletop_context, tabletop_grasp_sets

PROPS = settings(max_examples=25, deadline=None)
seeds = st.integers(0, 2**32 - 1)
CTX = tabletop_context()
PANDA = ParallelJawGripper.panda()


def make(n: int = 5, seed: int = 0) -> GraspSet:
    """float64 numpy grasps with scores, contacts and the Panda gripper."""
    return random_tabletop_grasps(n, np.random.default_rng(seed), CTX)


def random_pose(rng: np.random.Generator) -> np.ndarray:
    return se3.pose_from_rotmat_translation(se3.random_rotmat(1, rng)[0], rng.uniform(-1, 1, size=3))


def in_backend(g: GraspSet, backend) -> GraspSet:
    """``g`` converted to the fixture's backend and dtype (every array follows the poses)."""
    if backend.name == "torch":
        return g.torch(dtype=backend.dtype)
    return replace(g, poses=g.poses.astype(backend.dtype))


def arrays(g: GraspSet) -> dict[str, np.ndarray]:
    return {
        "poses": np.array(g.poses),
        "widths": np.array(g.widths),
        "scores": np.array(g.scores),
        "contacts": np.array(g.contacts),
    }


# ------------------------------------------------------------------------------ validation
class TestValidation:
    def test_valid_and_minimal(self):
        g = GraspSet(poses=np.eye(4)[None], widths=np.array([0.04]), frame="base")
        assert len(g) == 1 and g.scores is None and g.contacts is None and g.gripper is None
        assert repr(g) == "GraspSet(n=1, frame='base', numpy float64)"
        assert len(GraspSet(poses=np.zeros((0, 4, 4)), widths=np.zeros(0), frame="base")) == 0

    @pytest.mark.parametrize(
        ("field", "shape", "match"),
        [
            ("poses", (5, 3, 4), r"poses: expected shape \(N, 4, 4\), got \(5, 3, 4\)"),
            ("poses", (4, 4), r"poses: expected shape \(N, 4, 4\), got \(4, 4\)"),
            ("poses", (1, 5, 4, 4), r"poses: expected shape \(N, 4, 4\)"),
            ("widths", (5, 1), r"widths: expected shape \(N\), got \(5, 1\)"),
            ("widths", (), r"widths: expected shape \(N\), got \(\)"),
            ("scores", (5, 2), r"scores: expected shape \(N\)"),
            ("contacts", (5, 3), r"contacts: expected shape \(N, 2, 3\), got \(5, 3\)"),
        ],
    )
    def test_wrong_shapes(self, field, shape, match):
        kw = arrays(make())
        kw[field] = np.zeros(shape)
        if field == "poses":  # identity-like blocks, so only the shape is wrong
            kw[field][..., range(min(shape[-2:])), range(min(shape[-2:]))] = 1.0
        with pytest.raises(ShapeError, match=match):
            GraspSet(**kw, frame="base")

    @pytest.mark.parametrize(
        ("field", "n", "match"),
        [
            ("widths", 4, "widths: has 4 entries but poses has 5"),
            ("scores", 6, "scores: has 6 entries but poses has 5"),
            ("contacts", 3, "contacts: has 3 entries but poses has 5"),
        ],
    )
    def test_mismatched_lengths(self, field, n, match):
        kw = arrays(make())
        kw[field] = kw[field][:n] if n < 5 else np.concatenate([kw[field], kw[field][:1]])
        with pytest.raises(ShapeError, match=match):
            GraspSet(**kw, frame="base")

    @pytest.mark.parametrize(
        ("field", "index", "value"),
        [
            ("poses", (2, 0, 3), np.nan),
            ("poses", (4, 1, 1), np.inf),
            ("widths", (1,), np.nan),
            ("scores", (3,), -np.inf),
            ("contacts", (0, 1, 2), np.nan),
        ],
    )
    def test_non_finite_names_field_and_index(self, field, index, value):
        kw = arrays(make())
        kw[field][index] = value
        with pytest.raises(NonFiniteError, match=rf"{field}: contains NaN or inf at batch indices \[{index[0]}\]"):
            GraspSet(**kw, frame="base")

    def test_non_finite_torch(self):
        kw = {k: torch.as_tensor(v) for k, v in arrays(make()).items()}
        kw["poses"][3, 2, 2] = float("nan")
        with pytest.raises(NonFiniteError, match=r"poses: .* \[3\]"):
            GraspSet(**kw, frame="base")

    def test_non_orthonormal_rotation(self):
        kw = arrays(make())
        kw["poses"][1, :3, :3] *= 1.01
        with pytest.raises(NotARotationError, match=r"poses: rotation block is not orthonormal .* at indices \[1\]"):
            GraspSet(**kw, frame="base")

    def test_reflection_rejected(self):
        kw = arrays(make())
        kw["poses"][3, :3, 1] *= -1.0  # orthonormal, det -1 (left-handed)
        assert np.linalg.det(kw["poses"][3, :3, :3]) == pytest.approx(-1.0)
        with pytest.raises(NotARotationError, match=r"at indices \[3\]; worst deviation 2"):
            GraspSet(**kw, frame="base")

    @pytest.mark.parametrize(("col", "value"), [(0, 0.1), (3, 2.0), (2, 1e-5)])
    def test_bad_bottom_row(self, col, value):
        kw = arrays(make())
        kw["poses"][2, 3, col] = value
        with pytest.raises(ShapeError, match=r"poses: bottom row must be \[0, 0, 0, 1\] at indices \[2\]"):
            GraspSet(**kw, frame="base")

    def test_negative_width(self):
        kw = arrays(make())
        kw["widths"][[0, 3]] = -1e-3
        with pytest.raises(WidthError, match=r"widths: negative width at indices \[0, 3\]"):
            GraspSet(**kw, frame="base")

    def test_width_above_gripper_max(self):
        kw = arrays(make())
        kw["widths"][4] = 0.0805
        with pytest.raises(WidthError, match=r"above the 'panda' gripper's maximum 0.08 m at indices \[4\]"):
            GraspSet(**kw, frame="base", gripper=PANDA)
        # without a gripper there is no upper bound, and max_width itself is allowed
        assert len(GraspSet(**kw, frame="base")) == 5
        kw["widths"][4] = PANDA.max_width
        assert len(GraspSet(**kw, frame="base", gripper=PANDA)) == 5

    @pytest.mark.parametrize("frame", ["", None, 3])
    def test_bad_frame_name(self, frame):
        with pytest.raises(FrameError, match="frame: expected a non-empty frame name"):
            GraspSet(poses=np.eye(4)[None], widths=np.array([0.04]), frame=frame)

    def test_float32_accepted(self):
        g64 = make()
        g = GraspSet(poses=np.float32(g64.poses), widths=g64.widths, frame="base", scores=g64.scores, gripper=PANDA)
        assert g.poses.dtype == g.widths.dtype == g.scores.dtype == np.float32  # follow the poses
        gt = g.torch()
        assert gt.poses.dtype == torch.float32 and gt.widths.dtype == torch.float32

    def test_inputs_converted_to_poses_backend(self):
        g = make()
        mixed = GraspSet(
            poses=torch.as_tensor(g.poses), widths=g.widths.tolist(), frame="base", scores=g.scores, contacts=g.contacts
        )
        for a in (mixed.widths, mixed.scores, mixed.contacts):
            assert isinstance(a, torch.Tensor) and a.dtype == torch.float64
        assert GraspSet(poses=np.eye(4, dtype=int)[None], widths=[0], frame="b").poses.dtype == np.float64

    def test_frozen(self):
        g = make()
        with pytest.raises(AttributeError):
            g.frame = "camera"


# ----------------------------------------------------------------------- derived quantities
class TestDerived:
    def test_axes_and_translations(self):
        g = make()
        np.testing.assert_array_equal(g.rotations, g.poses[:, :3, :3])
        np.testing.assert_array_equal(g.translations, g.poses[:, :3, 3])
        np.testing.assert_array_equal(g.closing, g.poses[:, :3, 0])
        np.testing.assert_array_equal(g.approach, g.poses[:, :3, 2])

    def test_contacts_and_centres(self):
        g = make(8)
        c = g.contact_points()
        np.testing.assert_allclose(c, g.contacts, atol=1e-15)  # random_tabletop_grasps stores them
        np.testing.assert_allclose(g.centers(), c.mean(axis=1), atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(c[:, 1] - c[:, 0], axis=-1), g.widths, atol=1e-15)
        np.testing.assert_allclose(c[:, 1] - c[:, 0], g.widths[:, None] * g.closing, atol=1e-15)  # P1 -> P2 = +x
        np.testing.assert_allclose(g.centers(), g.translations + 0.1034 * g.approach, atol=1e-15)

    def test_explicit_gripper_overrides(self):
        g = replace(make(), gripper=None)
        short = ParallelJawGripper(name="short", contact_depth=0.09, fingertip_depth=0.095)
        np.testing.assert_allclose(g.centers(short), g.translations + 0.09 * g.approach, atol=1e-15)
        np.testing.assert_allclose(g.centers(), g.translations + PANDA.contact_depth * g.approach, atol=1e-15)


# --------------------------------------------------------------------------------- transforms
class TestTransformed:
    @PROPS
    @given(g=tabletop_grasp_sets(n_max=6), seed=seeds)
    def test_round_trip(self, g, seed):
        T = random_pose(np.random.default_rng(seed))
        there = g.transformed(T, "world")
        assert there.frame == "world"
        back = there.transformed(se3.pose_inverse(T), "base")
        assert back.frame == "base"
        np.testing.assert_allclose(back.poses, g.poses, atol=1e-12)
        np.testing.assert_allclose(back.contacts, g.contacts, atol=1e-12)
        np.testing.assert_array_equal(there.widths, g.widths)
        np.testing.assert_array_equal(there.scores, g.scores)
        assert there.gripper == g.gripper

    @PROPS
    @given(g=tabletop_grasp_sets(n_max=6), seed=seeds)
    def test_contacts_move_with_the_frame(self, g, seed):
        T = random_pose(np.random.default_rng(seed))
        there = g.transformed(T, "world")
        np.testing.assert_allclose(there.contacts, se3.transform_points(T, g.contacts), atol=1e-12)
        np.testing.assert_allclose(there.contact_points(), there.contacts, atol=1e-12)
        np.testing.assert_allclose(there.centers(), se3.transform_points(T, g.centers()), atol=1e-12)
        np.testing.assert_allclose(there.poses, T @ g.poses, atol=1e-12)

    def test_backends(self, backend):
        g = in_backend(make(4), backend)
        T = random_pose(np.random.default_rng(1))
        there = g.transformed(T, "world")  # a float64 numpy T is converted to the grasps' backend
        backend.assert_native(there.poses)
        backend.assert_native(there.contacts)
        backend.assert_close(there.poses, T @ np.asarray(g.numpy().poses, dtype=np.float64), scale=4)

    def test_bad_transform(self):
        g = make()
        with pytest.raises(ShapeError, match=r"T_target_from_source: expected shape \(4, 4\), got \(5, 4, 4\)"):
            g.transformed(np.broadcast_to(np.eye(4), (5, 4, 4)), "world")
        T = np.eye(4)
        T[:3, :3] *= 2.0
        with pytest.raises(NotARotationError, match="T_target_from_source"):
            g.transformed(T, "world")

    @pytest.mark.parametrize(
        ("index", "value", "error"),
        [((0, 3), np.nan, NonFiniteError), ((3, 2), 0.5, ShapeError)],
        ids=["nan", "bottom"],
    )
    def test_bad_transform_values_name_the_transform(self, index, value, error):
        T = np.eye(4)
        T[index] = value
        with pytest.raises(error, match="T_target_from_source"):
            make().transformed(T, "world")


# -------------------------------------------------------------------------------- symmetry
class TestSwapFingers:
    def test_properties(self, backend):
        g = in_backend(make(6), backend)
        s = g.swap_fingers()
        backend.assert_native(s.poses)
        backend.assert_close(s.closing, -np.asarray(g.numpy().closing))
        backend.assert_close(s.poses[:, :3, 1], -np.asarray(g.numpy().poses[:, :3, 1]))
        backend.assert_close(s.approach, g.numpy().approach)
        backend.assert_close(s.translations, g.numpy().translations)
        backend.assert_close(s.centers(), g.numpy().centers())
        backend.assert_close(s.contacts[:, 0], g.numpy().contacts[:, 1])
        backend.assert_close(s.contacts[:, 1], g.numpy().contacts[:, 0])
        backend.assert_close(s.contact_points(), np.flip(np.asarray(g.numpy().contact_points()), axis=1), scale=4)
        assert s.frame == g.frame

    def test_twice_is_identity(self):
        g = make(6)
        twice = g.swap_fingers().swap_fingers()
        np.testing.assert_array_equal(twice.poses, g.poses)
        np.testing.assert_array_equal(twice.contacts, g.contacts)

    def test_is_half_turn_about_approach(self):
        g = make(6)
        half_turn = se3.pose_from_rotmat_translation(
            se3.rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), math.pi), np.zeros(3)
        )
        np.testing.assert_allclose(g.swap_fingers().poses, g.poses @ half_turn, atol=1e-15)

    def test_without_contacts(self):
        g = replace(make(), contacts=None).swap_fingers()
        assert g.contacts is None


class TestGraspPoseErrors:
    def test_identical_is_zero(self):
        g = make()
        for sym in (True, False):
            dt, dr, dw = grasp_pose_errors(g, g, symmetric=sym)
            np.testing.assert_allclose(dt, 0.0, atol=1e-15)
            np.testing.assert_allclose(dr, 0.0, atol=1e-12)  # atan2 form: no sqrt(eps) loss at 0
            np.testing.assert_array_equal(dw, 0.0)

    def test_swapped_set(self):
        g = make(7)
        dt, dr_sym, dw = grasp_pose_errors(g, g.swap_fingers(), symmetric=True)
        _, dr_strict, _ = grasp_pose_errors(g, g.swap_fingers(), symmetric=False)
        np.testing.assert_allclose(dt, 0.0, atol=1e-15)
        np.testing.assert_allclose(dr_sym, 0.0, atol=1e-12)
        np.testing.assert_allclose(dr_strict, math.pi, atol=1e-12)
        np.testing.assert_array_equal(dw, 0.0)

    @pytest.mark.parametrize(("angle", "strict", "sym"), [(0.3, 0.3, 0.3), (math.pi - 0.3, math.pi - 0.3, 0.3)])
    def test_hand_example(self, angle, strict, sym):
        g = make(3)
        spin = se3.pose_from_rotmat_translation(
            se3.rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), angle), np.zeros(3)
        )
        shift = np.eye(4)
        shift[:3, 3] = [0.03, 0.04, 0.0]
        # spin about each grasp's own approach axis (right-multiply), then shift in the frame by 5 cm
        moved = replace(g, poses=shift @ g.poses @ spin, widths=g.widths + 0.002, scores=None, contacts=None)
        dt, dr_sym, dw = grasp_pose_errors(g, moved)
        _, dr_strict, _ = grasp_pose_errors(g, moved, symmetric=False)
        np.testing.assert_allclose(dt, 0.05, atol=1e-14)
        np.testing.assert_allclose(dr_strict, strict, atol=1e-12)
        np.testing.assert_allclose(dr_sym, sym, atol=1e-12)
        np.testing.assert_allclose(dw, 0.002, atol=1e-15)

    @PROPS
    @given(a=tabletop_grasp_sets(n_max=6), seed=seeds)
    def test_symmetric_bounded_by_strict(self, a, seed):
        b = random_tabletop_grasps(len(a), np.random.default_rng(seed), CTX)
        _, dr_sym, _ = grasp_pose_errors(a, b)
        _, dr_strict, _ = grasp_pose_errors(a, b, symmetric=False)
        assert np.all(dr_sym <= dr_strict + 1e-15)
        np.testing.assert_allclose(
            dr_sym, np.minimum(dr_strict, grasp_pose_errors(a, b.swap_fingers(), symmetric=False)[1])
        )

    def test_frame_and_length_mismatch(self):
        g = make()
        with pytest.raises(FrameError, match=r"frames differ \('base' vs 'camera'\)"):
            grasp_pose_errors(g, replace(g, frame="camera"))
        with pytest.raises(ShapeError, match=r"lengths differ \(5 vs 2\)"):
            grasp_pose_errors(g, g.subset(slice(0, 2)))

    def test_torch_and_gradcheck(self):
        g = make(3)
        R = torch.as_tensor(g.rotations)
        target = g.torch()

        def errors(t, angle):
            spin = se3.rotmat_from_axis_angle(torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64), angle)
            poses = se3.pose_from_rotmat_translation(R @ spin, t)
            dt, dr, _ = grasp_pose_errors(GraspSet(poses=poses, widths=target.widths, frame="base"), target)
            return dt, dr

        t = (torch.as_tensor(g.translations) + 0.01).requires_grad_()
        angle = torch.tensor([0.4, -1.0, 2.5], dtype=torch.float64, requires_grad=True)
        dt, dr = errors(t, angle)
        assert isinstance(dt, torch.Tensor)
        np.testing.assert_allclose(dr.detach().numpy(), [0.4, 1.0, math.pi - 2.5], atol=1e-12)
        assert torch.autograd.gradcheck(errors, (t, angle))


# ---------------------------------------------------------------------- subset / concatenate
class TestSubsetConcatenate:
    @pytest.mark.parametrize(
        "index",
        [np.array([4, 0, 2]), slice(1, 4), np.array([True, False, True, False, True])],
        ids=["ints", "slice", "mask"],
    )
    def test_subset(self, index):
        g = make()
        s = g.subset(index)
        for name in ("poses", "widths", "scores", "contacts"):
            np.testing.assert_array_equal(getattr(s, name), getattr(g, name)[index])
        assert s.frame == g.frame and s.gripper == g.gripper

    def test_subset_torch(self):
        g = make().torch()
        s = g.subset(torch.tensor([3, 1]))
        np.testing.assert_array_equal(s.poses.numpy(), make().poses[[3, 1]])

    def test_concatenate(self):
        a, b = make(3, seed=1), make(4, seed=2)
        c = GraspSet.concatenate([a, b])
        assert len(c) == 7 and c.frame == "base"
        for name in ("poses", "widths", "scores", "contacts"):
            np.testing.assert_array_equal(getattr(c, name), np.concatenate([getattr(a, name), getattr(b, name)]))
        assert GraspSet.concatenate([a]).poses.shape == (3, 4, 4)

    def test_concatenate_drops_optional_fields_unless_all_have_them(self):
        a, b = make(3, seed=1), replace(make(2, seed=2), scores=None, contacts=None)
        c = GraspSet.concatenate([a, b])
        assert c.scores is None and c.contacts is None and len(c) == 5

    def test_concatenate_errors(self):
        a = make(2)
        with pytest.raises(FrameError, match=r"different frames \['base', 'camera'\]"):
            GraspSet.concatenate([a, replace(a, frame="camera")])
        with pytest.raises(ShapeError, match="at least one"):
            GraspSet.concatenate([])


# ----------------------------------------------------------------------------- conversions
class TestConversions:
    def test_torch_and_back_keep_values(self):
        g = make()
        t = g.torch()
        for name in ("poses", "widths", "scores", "contacts"):
            v = getattr(t, name)
            assert isinstance(v, torch.Tensor) and v.dtype == torch.float64
            np.testing.assert_array_equal(v.numpy(), getattr(g, name))
        back = t.numpy()
        for name in ("poses", "widths", "scores", "contacts"):
            v = getattr(back, name)
            assert isinstance(v, np.ndarray)
            np.testing.assert_array_equal(v, getattr(g, name))
        assert back.frame == g.frame and back.gripper == g.gripper
        assert "torch torch.float64" in repr(t)

    def test_torch_dtype(self):
        t = make().torch(dtype=torch.float32)
        assert t.poses.dtype == t.widths.dtype == t.contacts.dtype == torch.float32
        np.testing.assert_allclose(t.poses.numpy(), make().poses, atol=1e-7)

    def test_numpy_of_tensor_requiring_grad(self):
        g = make()
        poses = torch.as_tensor(g.poses).requires_grad_()
        n = GraspSet(poses=poses, widths=g.widths, frame="base").numpy()
        assert isinstance(n.poses, np.ndarray)
        np.testing.assert_array_equal(n.poses, g.poses)

    def test_with_scores(self):
        g = make()
        s = g.with_scores(np.arange(5))
        np.testing.assert_array_equal(s.scores, np.arange(5.0))
        with pytest.raises(ShapeError, match="scores"):
            g.with_scores(np.arange(4))


class TestTrustedConstruction:
    """``GraspSet(..., validate=False)``: the trusted path skips every check; the default keeps them."""

    def test_default_validates_trusted_does_not(self):
        bad = np.tile(np.eye(4), (2, 1, 1))
        bad[1, :3, :3] *= 2.0  # not a rotation
        with pytest.raises(NotARotationError, match=r"indices \[1\]"):
            GraspSet(poses=bad, widths=np.array([0.01, 0.02]), frame="base")
        g = GraspSet(poses=bad, widths=np.array([0.01, 0.02]), frame="base", validate=False)
        assert len(g) == 2 and g.poses is not None

    def test_trusted_set_equals_validated_set(self):
        g = make(6)
        t = GraspSet(g.poses, g.widths, g.frame, g.scores, g.contacts, g.gripper, validate=False)
        for attr in ("poses", "widths", "scores", "contacts"):
            np.testing.assert_array_equal(getattr(t, attr), getattr(g, attr))
        assert t.gripper == g.gripper and t.frame == g.frame

    def test_replace_revalidates(self):
        g = make(2)
        with pytest.raises(WidthError):
            replace(g, widths=np.array([-1.0, 0.01]))

    def test_transformed_result_is_still_a_valid_set(self):
        g = make(5)
        T = random_pose(np.random.default_rng(9))
        moved = g.transformed(T, "camera")
        GraspSet(moved.poses, moved.widths, "camera", moved.scores, moved.contacts, moved.gripper)
        np.testing.assert_allclose(moved.poses, T @ g.poses, atol=1e-15)

"""graspkit.core.representation: CodecContext validation and frame changes, the Representation
protocol, BaseRepresentation.check_fields / check_unit (through a tiny codec defined here),
convert() and representation_summary()."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest
import torch
from hypothesis import given, settings

from graspkit.core import se3
from graspkit.core.errors import ContextError, FieldError, FrameError, NonFiniteError, NotARotationError, ShapeError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import (
    BaseRepresentation,
    CodecContext,
    Fields,
    FieldSpec,
    Representation,
    convert,
    representation_summary,
)
from graspkit.testing import random_tabletop_grasps, tabletop_context, tabletop_grasp_sets

PROPS = settings(max_examples=25, deadline=None)
CTX = tabletop_context()


class CentreWidth(BaseRepresentation):
    """Toy codec: contact centre (camera frame), closing direction and width. Decoding puts
    the approach along camera +z (a simple, lossy codec for exercising the base class)."""

    name = "centre_width"
    fields = (
        FieldSpec("centre", (3,), "m", "camera", "midpoint of the contacts"),
        FieldSpec("closing", (3,), "1", "camera", "unit closing direction"),
        FieldSpec("width", (), "m", "none"),
    )
    output_frame = "camera"

    def encode(self, grasps: GraspSet, context: CodecContext) -> Fields:
        g = context.grasps_in(grasps, "camera", self.name)
        return {"centre": g.centers(context.gripper), "closing": g.closing, "width": g.widths}

    def decode(self, fields: Mapping, context: CodecContext) -> GraspSet:
        f, n = self.check_fields(fields)
        self.check_unit(f["closing"], "closing")
        z = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, 3))
        x = f["closing"] - se3.dot(f["closing"], z)[:, None] * z
        x = se3.normalize(x)
        R = se3.rotmat_from_columns(x, se3.cross(z, x), z)
        t = f["centre"] - context.gripper.contact_depth * z
        return GraspSet(poses=se3.pose_from_rotmat_translation(R, t), widths=f["width"], frame="camera")


class PixelOnly(BaseRepresentation):
    name = "pixel_only"
    fields = (FieldSpec("uv", (2,), "px", "pixel"),)
    output_frame = "camera"

    def encode(self, grasps: GraspSet, context: CodecContext) -> Fields:
        cam = context.require_intrinsics(self.name)
        return {"uv": cam.project(context.grasps_in(grasps, "camera", self.name).centers())}

    def decode(self, fields: Mapping, context: CodecContext) -> GraspSet:  # pragma: no cover - unused
        raise NotImplementedError


def valid_fields(n: int = 4) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    closing = se3.normalize(rng.normal(size=(n, 3)))
    return {"centre": rng.normal(size=(n, 3)), "closing": closing, "width": rng.uniform(0, 0.08, size=n)}


# ---------------------------------------------------------------------------- CodecContext
class TestCodecContextValidation:
    def test_defaults(self):
        ctx = CodecContext()
        assert ctx.intrinsics is None and ctx.T_base_from_cam is None and ctx.angle_policy == "clamp"
        np.testing.assert_array_equal(ctx.platform_normal, [0.0, 0.0, 1.0])
        assert ctx.gripper == ParallelJawGripper.panda()

    @pytest.mark.parametrize("normal", [(0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.6, 0.0, 0.81)])
    def test_non_unit_platform_normal(self, normal):
        with pytest.raises(ShapeError, match="platform_normal: must be a unit vector, got norm"):
            CodecContext(platform_normal=np.array(normal))

    def test_platform_normal_shape_and_finite(self):
        with pytest.raises(ShapeError, match=r"platform_normal: expected shape \(3\), got \(1, 3\)"):
            CodecContext(platform_normal=np.array([[0.0, 0.0, 1.0]]))
        with pytest.raises(NonFiniteError, match="platform_normal"):
            CodecContext(platform_normal=np.array([np.nan, 0.0, 1.0]))

    def test_tilted_unit_normal_accepted(self):
        n = np.array([0.0, 0.6, 0.8])
        np.testing.assert_array_equal(CodecContext(platform_normal=n).platform_normal, n)
        assert CodecContext(platform_normal=[0, 0, 1]).platform_normal.dtype == np.float64

    def test_bad_T_base_from_cam(self):
        with pytest.raises(ShapeError, match=r"T_base_from_cam: expected shape \(4, 4\), got \(3, 4\)"):
            CodecContext(T_base_from_cam=np.eye(4)[:3])
        with pytest.raises(ShapeError, match="T_base_from_cam"):
            CodecContext(T_base_from_cam=np.eye(4)[None])
        T = np.eye(4)
        T[1, 3] = np.nan
        with pytest.raises(NonFiniteError, match="T_base_from_cam"):
            CodecContext(T_base_from_cam=T)
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, 1.0, -1.0])
        with pytest.raises(NotARotationError, match="T_base_from_cam"):
            CodecContext(T_base_from_cam=T)

    def test_T_base_from_cam_bottom_row(self):
        T = np.eye(4)
        T[3, 2] = 1.0
        with pytest.raises(ShapeError, match="T_base_from_cam"):
            CodecContext(T_base_from_cam=T)

    @pytest.mark.parametrize("policy", ["wrap", "", None])
    def test_bad_angle_policy(self, policy):
        with pytest.raises(ContextError, match="angle_policy: expected 'clamp' or 'raise'"):
            CodecContext(angle_policy=policy)

    def test_torch_pose_kept(self):
        T = torch.as_tensor(se3.look_at((0.0, -0.5, 0.5), (0.0, 0.0, 0.0)), dtype=torch.float32)
        ctx = CodecContext(T_base_from_cam=T)
        assert isinstance(ctx.T_base_from_cam, torch.Tensor) and ctx.T_base_from_cam.dtype == torch.float32


class TestCodecContextHelpers:
    def test_like_conversions(self, backend):
        like = backend(np.zeros(3))
        T = CTX.T_base_from_cam_like(like, "test")
        backend.assert_native(T)
        backend.assert_close(T, CTX.T_base_from_cam)
        n = CTX.platform_normal_like(like)
        backend.assert_native(n)
        backend.assert_close(n, [0.0, 0.0, 1.0])

    def test_missing_things_name_the_caller(self):
        ctx = CodecContext()
        with pytest.raises(ContextError, match="my_codec: needs camera intrinsics"):
            ctx.require_intrinsics("my_codec")
        with pytest.raises(ContextError, match="my_codec: needs T_base_from_cam"):
            ctx.T_base_from_cam_like(np.zeros(3), "my_codec")
        assert CTX.require_intrinsics("x") is CTX.intrinsics

    def test_tabletop_context_geometry(self):
        """Camera at ``eye`` looking at the base origin; the origin projects to the image centre."""
        T = CTX.T_base_from_cam
        np.testing.assert_allclose(T[:3, 3], [0.0, -0.45, 0.55])
        origin_cam = se3.transform_points(se3.pose_inverse(T), np.zeros(3))
        np.testing.assert_allclose(origin_cam, [0.0, 0.0, np.hypot(0.45, 0.55)], atol=1e-12)
        np.testing.assert_allclose(CTX.intrinsics.project(origin_cam), [159.5, 119.5], atol=1e-10)


class TestGraspsIn:
    @PROPS
    @given(g=tabletop_grasp_sets(n_max=6))
    def test_base_camera_round_trip(self, g):
        cam = CTX.grasps_in(g, "camera", "test")
        assert cam.frame == "camera"
        np.testing.assert_allclose(cam.poses, se3.pose_inverse(CTX.T_base_from_cam) @ g.poses, atol=1e-12)
        # random_tabletop_grasps promises the visible contact P1 is in front of the camera
        assert np.all(cam.contacts[:, 0, 2] > 0)
        back = CTX.grasps_in(cam, "base", "test")
        assert back.frame == "base"
        np.testing.assert_allclose(back.poses, g.poses, atol=1e-12)
        np.testing.assert_allclose(back.contacts, g.contacts, atol=1e-12)

    def test_camera_frame_helper_agrees(self):
        g_cam = random_tabletop_grasps(5, np.random.default_rng(1), CTX, frame="camera")
        g_base = random_tabletop_grasps(5, np.random.default_rng(1), CTX, frame="base")
        np.testing.assert_allclose(CTX.grasps_in(g_cam, "base", "t").poses, g_base.poses, atol=1e-12)

    def test_same_frame_is_a_no_op(self):
        g = random_tabletop_grasps(3, np.random.default_rng(2), CTX)
        assert CTX.grasps_in(g, "base", "t") is g

    def test_torch_grasps(self):
        g = random_tabletop_grasps(3, np.random.default_rng(3), CTX).torch(dtype=torch.float32)
        cam = CTX.grasps_in(g, "camera", "t")
        assert isinstance(cam.poses, torch.Tensor) and cam.poses.dtype == torch.float32
        np.testing.assert_allclose(
            cam.poses.numpy(), se3.pose_inverse(CTX.T_base_from_cam) @ g.numpy().poses.astype(np.float64), atol=1e-5
        )

    def test_missing_pose_and_unknown_frame(self):
        g = random_tabletop_grasps(3, np.random.default_rng(4), CTX)
        with pytest.raises(ContextError, match="my_codec: needs T_base_from_cam"):
            CodecContext().grasps_in(g, "camera", "my_codec")
        with pytest.raises(FrameError, match="my_codec: cannot express grasps in frame 'base' in the 'world' frame"):
            CTX.grasps_in(g, "world", "my_codec")
        with pytest.raises(FrameError, match="frame 'object'"):
            CTX.grasps_in(GraspSet(poses=g.poses, widths=g.widths, frame="object"), "camera", "my_codec")


# --------------------------------------------------------------------- BaseRepresentation
class TestProtocol:
    def test_is_a_representation(self):
        rep = CentreWidth()
        assert isinstance(rep, Representation)
        assert rep.field_names == ("centre", "closing", "width")
        assert repr(rep) == "<Representation centre_width: centre, closing, width -> camera>"

    def test_field_spec_frozen(self):
        spec = CentreWidth.fields[0]
        with pytest.raises(AttributeError):
            spec.name = "x"

    def test_summary(self):
        rows = representation_summary(CentreWidth())
        assert rows[2] == {"name": "width", "shape": (), "units": "m", "frame": "none", "description": ""}
        assert [r["name"] for r in rows] == ["centre", "closing", "width"]

    def test_encode_decode_and_convert(self):
        g = random_tabletop_grasps(4, np.random.default_rng(5), CTX)
        rep = CentreWidth()
        f = rep.encode(g, CTX)
        out = rep.decode(f, CTX)
        assert out.frame == "camera"
        np.testing.assert_allclose(out.centers(), f["centre"], atol=1e-12)
        np.testing.assert_allclose(out.widths, g.widths)
        uv = convert(f, rep, PixelOnly(), CTX)["uv"]
        np.testing.assert_allclose(uv, CTX.intrinsics.project(f["centre"]), atol=1e-9)
        with pytest.raises(ContextError, match="pixel_only: needs camera intrinsics"):
            PixelOnly().encode(g, CodecContext(T_base_from_cam=CTX.T_base_from_cam))


class TestCheckFields:
    def test_valid(self):
        f, n = CentreWidth().check_fields(valid_fields(4))
        assert n == 4 and set(f) == {"centre", "closing", "width"}
        np.testing.assert_array_equal(f["width"], valid_fields(4)["width"])

    def test_converted_to_first_fields_dtype(self, backend):
        raw = valid_fields(3)
        if backend.name == "torch":
            mixed = {
                "centre": backend(raw["centre"]),
                "closing": torch.as_tensor(raw["closing"]),
                "width": torch.as_tensor(raw["width"], dtype=torch.float16),
            }
        else:
            mixed = {
                "centre": backend(raw["centre"]),
                "closing": raw["closing"].tolist(),
                "width": np.float16(raw["width"]),
            }
        f, n = CentreWidth().check_fields(mixed)
        assert n == 3
        raw["width"] = np.float16(raw["width"])  # the half-precision input, upcast exactly
        for name in ("centre", "closing", "width"):
            backend.assert_native(f[name])
            backend.assert_close(f[name], raw[name])

    def test_mixed_torch_and_numpy_rejected(self):
        raw = valid_fields(3)
        with pytest.raises(FieldError, match=r"centre_width: fields mix torch tensors \['width'\] with other arrays"):
            CentreWidth().check_fields({**raw, "width": torch.as_tensor(raw["width"])})

    def test_integers_become_floats(self):
        f, _ = PixelOnly().check_fields({"uv": np.array([[1, 2], [3, 4]])})
        assert f["uv"].dtype == np.float64

    def test_missing_and_unknown(self):
        fields = valid_fields()
        del fields["closing"]
        with pytest.raises(
            FieldError, match=r"centre_width: fields must be exactly .* missing \['closing'\], unknown \[\]"
        ):
            CentreWidth().check_fields(fields)
        fields = {**valid_fields(), "angle": np.zeros(4)}
        with pytest.raises(FieldError, match=r"missing \[\], unknown \['angle'\]"):
            CentreWidth().check_fields(fields)

    def test_not_a_mapping(self):
        with pytest.raises(FieldError, match="fields must be a mapping of name -> array, got list"):
            CentreWidth().check_fields([np.zeros((4, 3))])

    @pytest.mark.parametrize(
        ("name", "shape", "match"),
        [
            ("centre", (4, 2), r"centre_width.centre: expected shape \(N, 3\), got \(4, 2\)"),
            ("closing", (3,), r"centre_width.closing: expected shape \(N, 3\), got \(3,\)"),
            ("width", (4, 1), r"centre_width.width: expected shape \(N\), got \(4, 1\)"),
            ("width", (), r"centre_width.width: expected shape \(N\), got \(\)"),
        ],
    )
    def test_shape_mismatch(self, name, shape, match):
        fields = {**valid_fields(), name: np.zeros(shape)}
        with pytest.raises(ShapeError, match=match):
            CentreWidth().check_fields(fields)

    def test_inconsistent_n(self):
        fields = valid_fields()
        fields["width"] = fields["width"][:3]
        with pytest.raises(ShapeError, match=r"centre_width\.width: has 3 grasps, centre has 4"):
            CentreWidth().check_fields(fields)

    @pytest.mark.parametrize(("name", "index"), [("centre", (2, 1)), ("width", (0,)), ("closing", (3, 0))])
    def test_nan(self, name, index):
        fields = valid_fields()
        fields[name][index] = np.nan
        with pytest.raises(
            NonFiniteError, match=rf"centre_width.{name}: contains NaN or inf at batch indices \[{index[0]}\]"
        ):
            CentreWidth().check_fields(fields)

    def test_check_unit(self, backend):
        rep = CentreWidth()
        v = backend([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0005], [0.0, 2.0, 0.0], [0.6, 0.8, 0.0]])
        with pytest.raises(
            FieldError, match=r"centre_width.closing: not a unit vector \(\|norm-1\| > 0.001\) at \[2\]"
        ):
            rep.check_unit(v, "closing")
        rep.check_unit(v[[0, 1, 3]], "closing")  # within the default tolerance
        with pytest.raises(FieldError, match=r"at \[1\]"):
            rep.check_unit(v[[0, 1, 3]], "closing", tol=1e-4)

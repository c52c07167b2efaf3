"""Bad inputs raise typed graspkit errors naming what is wrong."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import (
    ConfigError,
    ContextError,
    NonFiniteError,
    NotARotationError,
    ShapeError,
)
from graspkit.render import GeometryLayer, RenderObject, get_style, render, render_geometry

MESH = trimesh.creation.box((0.05, 0.05, 0.05))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"material": "glass"}, ConfigError, "material"),
        ({"rgb": (1.2, 0.0, 0.0)}, ConfigError, "rgb"),
        ({"rgb": (1.0, 0.0)}, ShapeError, "rgb"),
        ({"rgb": (np.nan, 0.0, 0.0)}, NonFiniteError, "rgb"),
        ({"roughness": -0.1}, ConfigError, "roughness"),
        ({"T_world_from_obj": np.eye(3)}, ShapeError, "T_world_from_obj"),
        ({"T_world_from_obj": np.full((4, 4), np.inf)}, NonFiniteError, "T_world_from_obj"),
        ({"T_world_from_obj": np.diag([2.0, 1.0, 1.0, 1.0])}, NotARotationError, "T_world_from_obj"),
        ({"T_world_from_obj": np.diag([-1.0, 1.0, 1.0, 1.0])}, NotARotationError, "T_world_from_obj"),
        ({"T_world_from_obj": np.vstack([np.eye(4)[:3], [0, 0, 1, 1]])}, ShapeError, "bottom row"),
        ({"mesh": trimesh.Trimesh()}, ShapeError, "no faces"),
        ({"mesh": "box.obj"}, ShapeError, "trimesh"),
    ],
)
def test_render_object_validation(kwargs, error, match):
    args = {"mesh": MESH, "T_world_from_obj": np.eye(4), "material": "normal", "rgb": (0.5, 0.5, 0.5)} | kwargs
    with pytest.raises(error, match=match):
        RenderObject(**args)


def test_render_object_accepts_good_input():
    obj = RenderObject(MESH, np.eye(4).tolist(), "reflective", [1, 1, 1])
    assert obj.T_world_from_obj.dtype == np.float64 and obj.rgb.shape == (3,)


def test_pose_is_checked_in_its_own_dtype_then_stored_as_float64():
    """graspkit.core.checks.check_pose with its dtype tolerance (1e-4 float32, 1e-8 float64)."""
    R = se3.rotmat_from_axis_angle(np.array([1.0, 2.0, 3.0]), np.array(0.7))
    T32 = se3.pose_from_rotmat_translation(R, np.array([0.1, 0.2, 0.3])).astype(np.float32)
    obj = RenderObject(MESH, T32)  # float32 rounding (~1e-7) is within float32's tolerance
    assert obj.T_world_from_obj.dtype == np.float64
    np.testing.assert_array_equal(obj.T_world_from_obj, T32.astype(np.float64))
    off = np.eye(4)
    off[0, 0] = 1.0 + 1e-6
    with pytest.raises(NotARotationError, match=r"T_world_from_obj: .*tolerance 1e-08"):
        RenderObject(MESH, off)
    RenderObject(MESH, off.astype(np.float32))


@pytest.fixture
def camera():
    return CameraIntrinsics(fx=30.0, fy=30.0, cx=15.5, cy=11.5, width=32, height=24), np.eye(4)


def test_render_argument_errors(camera):
    K, T = camera
    style = get_style("studio_grey")
    with pytest.raises(ContextError, match="fx"):
        render_geometry([], K.model_copy(update={"fy": 31.0}), T)
    with pytest.raises(ContextError, match="intrinsics"):
        render_geometry([], K.K, T)
    with pytest.raises(ShapeError, match="T_world_from_cam"):
        render_geometry([], K, np.eye(3))
    with pytest.raises(NotARotationError, match="T_world_from_cam"):
        render_geometry([], K, np.diag([1.0, 1.0, 2.0, 1.0]))
    with pytest.raises(ConfigError, match=r"objects\[0\]"):
        render_geometry([MESH], K, T)
    for bad in ({"spp": 0}, {"spp": 2.5}, {"max_depth": 0}, {"seed": -1}, {"seed": 2**32}, {"spp": True}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            render([], K, T, style, **bad)
    with pytest.raises(ConfigError, match="style"):
        render([], K, T, "studio_grey")
    with pytest.raises(ConfigError, match="variant"):
        render_geometry([], K, T, variant="no_such_variant")
    with pytest.raises(ConfigError, match="monochrome"):
        render_geometry([], K, T, variant="llvm_ad_mono")  # rejected before Mitsuba sets it


def test_geometry_layer_shapes():
    with pytest.raises(ShapeError, match="normals"):
        GeometryLayer(np.zeros((4, 5)), np.zeros((4, 5)), np.zeros((4, 5), np.int32))
    with pytest.raises(ShapeError, match="depth"):
        GeometryLayer(np.zeros(5), np.zeros((5, 3)), np.zeros(5, np.int32))

"""The 2D overlay: lines at the projected contacts in the score colour, K = 0, frames, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import FieldError, FrameError, ShapeError
from graspkit.core.grasps import GraspSet
from graspkit.infer.overlay import LEGEND_HEIGHT, draw_grasp_overlay, project_grasp_lines, save_overlay, score_colors

CAM = CameraIntrinsics(fx=200.0, fy=200.0, cx=80.0, cy=60.0, width=160, height=120)  # integer pixels below
GREY = (60, 60, 60)


def _image():
    return np.full((CAM.height, CAM.width, 3), GREY, dtype=np.uint8)


def _grasp(centre, closing, approach, width):
    x = np.asarray(closing, float) / np.linalg.norm(closing)
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    R = np.stack([x, np.cross(z, x), z], axis=-1)
    t = np.asarray(centre, float) - 0.1034 * z
    return se3.pose_from_rotmat_translation(R, t)


def _camera_grasps():
    # two grasps 0.5 m in front of the camera, approaching along +z (away from the camera)
    poses = np.stack(
        [_grasp([-0.1, -0.05, 0.5], [1, 0, 0], [0, 0, 1], 0.06), _grasp([0.1, 0.08, 0.5], [0, 1, 0], [0, 0, 1], 0.04)]
    )
    return GraspSet(poses, np.array([0.06, 0.04]), "camera", scores=np.array([0.25, 1.0]))


def _project(p):
    # reference straight from the pinhole model, not CameraIntrinsics.project
    return np.array([CAM.fx * p[0] / p[2] + CAM.cx, CAM.fy * p[1] / p[2] + CAM.cy])


def test_score_colours_hand_values():
    np.testing.assert_array_equal(
        score_colors([0.0, 0.25, 0.5, 1.0, 2.0]), [[255, 0, 0], [255, 128, 0], [255, 255, 0], [0, 255, 0], [0, 255, 0]]
    )


@pytest.mark.parametrize("scale", [1, 3])
def test_lines_are_drawn_at_the_projected_contacts(scale):
    g = _camera_grasps()
    img = np.asarray(draw_grasp_overlay(_image(), g, CAM, scale=scale))
    assert img.shape == (CAM.height * scale + LEGEND_HEIGHT, CAM.width * scale, 3)
    colours = score_colors(g.scores)
    for i in range(2):
        p1, p2 = g.contact_points()[i]
        for point in (p1, p2, (p1 + p2) / 2):  # P1 (under the keypoint dot), P2, the line's middle
            u, v = (_project(point) + 0.5) * scale - 0.5
            np.testing.assert_array_equal(img[round(v), round(u)], colours[i])
    # far from both grasps the image is untouched
    np.testing.assert_array_equal(img[2 * scale, 2 * scale], GREY)


def test_approach_stub_points_back_along_the_approach():
    # a grasp approaching along -y (upwards in the image): the stub goes from the centre towards +v
    g = GraspSet(
        _grasp([0.0, 0.0, 0.5], [1, 0, 0], [0, -1, 0], 0.03)[None], np.array([0.03]), "camera", scores=np.array([0.5])
    )
    uv, in_front = project_grasp_lines(g, CAM, stub_length=0.05)
    assert in_front.all()
    np.testing.assert_allclose(uv[0, 3], _project(np.array([0.0, 0.05, 0.5])), atol=1e-9)
    img = np.asarray(draw_grasp_overlay(_image(), g, CAM, stub_length=0.05))
    u, v = _project(np.array([0.0, 0.03, 0.5]))
    np.testing.assert_array_equal(img[round(v), round(u)], score_colors([0.5])[0])


def test_base_frame_grasps_need_the_camera_pose():
    T_base_from_cam = se3.pose_from_rotmat_translation(
        se3.rotmat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.array(2.5)), np.array([0.1, -0.4, 0.6])
    )
    g_cam = _camera_grasps()
    g_base = g_cam.transformed(T_base_from_cam, "base")
    with pytest.raises(FrameError):
        draw_grasp_overlay(_image(), g_base, CAM)
    T_cam_from_base = se3.pose_inverse(T_base_from_cam)
    uv_cam, _ = project_grasp_lines(g_cam, CAM)
    uv_base, _ = project_grasp_lines(g_base, CAM, T_cam_from_frame=T_cam_from_base)
    np.testing.assert_allclose(uv_base, uv_cam, atol=1e-9)
    a = np.asarray(draw_grasp_overlay(_image(), g_cam, CAM))
    b = np.asarray(draw_grasp_overlay(_image(), g_base, CAM, T_cam_from_frame=T_cam_from_base))
    # the same drawing up to rasterisation of coordinates that differ by ~1e-14 px at pixel edges
    assert (a != b).any(axis=-1).mean() < 1e-3


def test_no_grasps_and_grasps_behind_the_camera(tmp_path):
    rgb = np.random.default_rng(0).integers(0, 255, (CAM.height, CAM.width, 3), dtype=np.uint8)
    empty = GraspSet(np.zeros((0, 4, 4)), np.zeros(0), "camera", scores=np.zeros(0))
    img = np.asarray(draw_grasp_overlay(rgb, empty, CAM))
    np.testing.assert_array_equal(img[: CAM.height], rgb)
    assert (img[CAM.height :, 70:].min(axis=-1) > 128).sum() > 20  # legend text (light grey on black) is drawn
    behind = GraspSet(
        _grasp([0.0, 0.0, -0.5], [1, 0, 0], [0, 0, 1], 0.03)[None], np.array([0.03]), "camera", scores=np.array([0.9])
    )
    img = np.asarray(draw_grasp_overlay(rgb, behind, CAM))
    np.testing.assert_array_equal(img[: CAM.height], rgb)
    path = save_overlay(tmp_path / "o.png", draw_grasp_overlay(rgb, behind, CAM))
    assert path.stat().st_size > 0 and [p.name for p in tmp_path.iterdir()] == ["o.png"]


def test_keypoint_dots_at_given_pixels():
    g = _camera_grasps()
    kp = np.array([[20.0, 100.0], [140.0, 15.0]])
    img = np.asarray(draw_grasp_overlay(_image(), g, CAM, keypoints=kp))
    colours = score_colors(g.scores)
    for (u, v), c in zip(kp, colours):
        np.testing.assert_array_equal(img[int(v), int(u)], c)
    with pytest.raises(ShapeError):
        draw_grasp_overlay(_image(), g, CAM, keypoints=kp[:1])


def test_bad_images():
    g = _camera_grasps()
    with pytest.raises(ShapeError):
        draw_grasp_overlay(_image()[:-1], g, CAM)
    with pytest.raises(FieldError):
        draw_grasp_overlay(_image().astype(np.float32), g, CAM)
    with pytest.raises(FieldError):
        draw_grasp_overlay(_image(), g, CAM, scale=0)

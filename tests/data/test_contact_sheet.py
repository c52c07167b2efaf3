"""Tests of the scene contact sheet (graspkit.data.contact_sheet)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from graspkit.core.errors import ConfigError
from graspkit.data import format as fmt
from graspkit.data.contact_sheet import (
    LABEL_HEIGHT,
    MATERIAL_COLORS,
    contact_sheet,
    main,
    save_contact_sheet,
)
from graspkit.testing import synthetic_scene_data

H, W = 48, 64


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory) -> Path:
    data = synthetic_scene_data(11, n_views=2, n_objects=3, layout="clutter", n_grasps=12)
    return fmt.write_scene(tmp_path_factory.mktemp("ds"), 3, data)


def _panel(sheet: np.ndarray, n: int, h: int = H, w: int = W) -> np.ndarray:
    x0, y0 = (n % 3) * w, (n // 3) * (h + LABEL_HEIGHT) + LABEL_HEIGHT
    return sheet[y0 : y0 + h, x0 : x0 + w]


def _label(sheet: np.ndarray, n: int) -> np.ndarray:
    x0, y0 = (n % 3) * W, (n // 3) * (H + LABEL_HEIGHT)
    return sheet[y0 : y0 + LABEL_HEIGHT, x0 : x0 + W]


def test_size_and_panels(scene_dir):
    scene = fmt.load_scene(scene_dir)
    view = scene.view(1)
    img = contact_sheet(scene, 1)
    assert img.mode == "RGB" and img.size == (3 * W, 2 * (H + LABEL_HEIGHT))
    sheet = np.asarray(img)
    for n in range(6):
        assert _panel(sheet, n).std() > 0, f"panel {n} is blank"
        assert _label(sheet, n).std() > 0, f"label {n} has no text"
    assert np.array_equal(_panel(sheet, 0), view.rgb)  # RGB as stored
    depth = _panel(sheet, 1)
    assert np.all(depth[view.depth == 0] == 0) and np.all(depth[view.depth > 0].max(axis=-1) > 0)
    sensor = _panel(sheet, 3)
    assert np.all(sensor[view.sensor_depth == 0] == 0)  # dropouts black
    normals = _panel(sheet, 2)
    valid = view.normal_valid
    want = np.round((view.normals[valid] + 1) / 2 * 255).astype(np.uint8)
    assert np.array_equal(normals[valid], want) and np.all(normals[~valid] == 0)
    instance = _panel(sheet, 5)
    assert np.all(instance[view.instance == -1] == 0)
    assert np.all(instance[view.instance == 0] == 70)


def test_keypoints_coloured_by_material(scene_dir):
    view = fmt.load_scene(scene_dir).view(0)
    valid = np.flatnonzero(view.keypoints.valid)
    assert len(set(view.material_index[valid].tolist())) > 1  # the fixture has several material classes
    for radius in (1, 3):
        panel = _panel(np.asarray(contact_sheet(scene_dir, 0, keypoint_radius=radius)), 4).astype(int)
        assert not np.array_equal(panel, view.rgb)
        for k in valid:
            colour = MATERIAL_COLORS[fmt.MATERIAL_CLASSES[view.material_index[k]]]
            u, v = np.round(view.keypoints.pixels[k]).astype(int)
            window = panel[max(v - radius, 0) : v + radius + 1, max(u - radius, 0) : u + radius + 1]
            assert np.all(window == colour, axis=-1).any(), (k, radius)
        # the last valid keypoint is drawn last: its centre pixel has its material colour
        k = valid[-1]
        u, v = np.round(view.keypoints.pixels[k]).astype(int)
        assert tuple(panel[v, u]) == MATERIAL_COLORS[fmt.MATERIAL_CLASSES[view.material_index[k]]]


def test_contact_line_of_a_single_keypoint(tmp_path):
    h, w = 120, 160  # large enough for contact lines of several pixels
    data = synthetic_scene_data(12, n_views=1, height=h, width=w)
    kp = data.views[0].keypoints
    ends = data.intrinsics.project(data.gripper.contact_points(kp.poses_cam, kp.widths))  # (K, 2, 2)
    k = int(np.argmax(np.where(kp.valid, np.abs(ends[:, 1] - ends[:, 0]).max(axis=1), -1.0)))  # longest valid
    one = fmt.ViewKeypoints(**{name: a[k : k + 1] for name, a in kp.arrays().items()})
    scene_dir = fmt.write_scene(tmp_path, 0, replace(data, views=[replace(data.views[0], keypoints=one)]))
    view = fmt.load_scene(scene_dir).view(0)
    panel = _panel(np.asarray(contact_sheet(scene_dir, 0, keypoint_radius=0)), 4, h, w).astype(int)
    colour = MATERIAL_COLORS[fmt.MATERIAL_CLASSES[view.material_index[0]]]
    p1, p2 = view.intrinsics.project(view.keypoint_grasps().contacts[0])
    length = np.abs(p2 - p1).max()
    assert length > 4
    for t in (0.25, 0.5, 0.75):  # points of the projected P1 -> P2 segment
        u, v = np.round(p1 + t * (p2 - p1)).astype(int)
        assert 0 <= u < w and 0 <= v < h
        assert np.all(panel[v - 1 : v + 2, u - 1 : u + 2] == colour, axis=-1).any(), t
    changed = np.any(panel != view.rgb, axis=-1)
    assert length < changed.sum() < 2 * (length + 2)  # a thin line and a dot, nothing else


def test_save_and_reload(scene_dir, tmp_path):
    out = save_contact_sheet(scene_dir, tmp_path / "sheets" / "sheet.png", view=1)
    assert out == tmp_path / "sheets" / "sheet.png"
    with Image.open(out) as im:
        im.load()
        assert im.format == "PNG" and im.size == (3 * W, 2 * (H + LABEL_HEIGHT))
        assert np.array_equal(np.asarray(im.convert("RGB")), np.asarray(contact_sheet(scene_dir, 1)))
    assert sorted(p.name for p in out.parent.iterdir()) == ["sheet.png"]  # no temporary left
    assert main([str(scene_dir), str(tmp_path / "cli.png"), "--view", "0"]) == 0
    assert (tmp_path / "cli.png").is_file()


def test_bad_arguments(scene_dir):
    with pytest.raises(ConfigError, match="keypoint_radius"):
        contact_sheet(scene_dir, 0, keypoint_radius=-1)
    with pytest.raises(IndexError, match="view 2 out of range"):
        contact_sheet(scene_dir, 2)
    with pytest.raises(fmt.SceneFormatError, match="no such scene folder"):
        contact_sheet(scene_dir.parent / "scene_999999")

"""The pixel <-> heatmap-cell convention and the Gaussian targets (graspkit.data.heatmaps), pinned once
for the dataset and the detector: cell (i, j) = (row, column) is centred on pixel (j s, i s)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import ConfigError, FieldError, NonFiniteError, ShapeError
from graspkit.data.heatmaps import (
    DEFAULT_RADIUS,
    as_keypoint_mask,
    cell_to_pixel,
    heatmap_shape,
    instance_at_cells,
    nearest_cells,
    pixel_to_cell,
    render_heatmap_targets,
)


# --------------------------------------------------------------------------- pixel <-> cell
def test_cell_pixel_mapping_hand_values_and_round_trip():
    # cell (row i=2, column j=3) at stride 4 is centred on pixel (u, v) = (12, 8)
    assert cell_to_pixel(torch.tensor([3.0, 2.0]), 4).tolist() == [12.0, 8.0]
    assert pixel_to_cell(torch.tensor([12.0, 8.0]), 4).tolist() == [3.0, 2.0]
    assert pixel_to_cell(torch.tensor([13.0, 6.0]), 4).tolist() == [3.25, 1.5]  # u_cell = u / s
    assert pixel_to_cell(np.array([13.0, 6.0]), 4).tolist() == [3.25, 1.5]  # numpy too
    uv = torch.rand(50, 2, dtype=torch.float64) * 500 - 0.5
    for s in (1, 2, 4, 8):
        torch.testing.assert_close(cell_to_pixel(pixel_to_cell(uv, s), s), uv, rtol=0, atol=1e-12)
        cells = torch.randint(0, 100, (20, 2)).double()
        torch.testing.assert_close(pixel_to_cell(cell_to_pixel(cells, s), s), cells, rtol=0, atol=0)
    with pytest.raises(ConfigError, match="stride"):
        pixel_to_cell(uv, 0)


def test_heatmap_shape_is_cells_with_centre_inside_image():
    assert heatmap_shape((64, 96), 4) == (16, 24)
    assert heatmap_shape((61, 83), 4) == (16, 21)
    for H in range(1, 40):
        h, _ = heatmap_shape((H, 5), 4)
        assert (h - 1) * 4 <= H - 1 < h * 4  # last cell centre inside, next one outside
    with pytest.raises(ConfigError, match="stride"):
        heatmap_shape((64, 96), 0)
    with pytest.raises(ConfigError, match="stride"):
        heatmap_shape((64, 96), 2.0)


def test_nearest_cells_hand_worked():
    # 48 x 64 image, stride 4 -> 12 x 16 cells; v = 9 -> 9 / 4 = 2.25 -> row 2, offset 0.25
    u = np.array([0.0, 1.99, 2.0, 3.0, 4.0, 5.0, 61.99, 62.0, 63.4])
    px = np.stack([u, np.full_like(u, 9.0)], axis=1).astype(np.float32)
    cells, offsets = nearest_cells(px, 4, heatmap_shape((48, 64), 4))
    assert cells.dtype == np.int64 and offsets.dtype == np.float32
    assert cells[:, 0].tolist() == [0, 0, 1, 1, 1, 1, 15, 15, 15]  # floor(u / 4 + 0.5), clipped to 15
    assert cells[:, 1].tolist() == [2] * 9
    # offset = u / s - cell: in [-0.5, 0.5), except the last half-cell (u >= 62) clipped into cell 15
    np.testing.assert_allclose(offsets[:, 0], [0.0, 0.4975, -0.5, -0.25, 0.0, 0.25, 0.4975, 0.5, 0.85], atol=1e-6)
    np.testing.assert_allclose(offsets[:, 1], 0.25)
    # torch, float64, batch dims
    tc, to = nearest_cells(torch.as_tensor(px, dtype=torch.float64).reshape(3, 3, 2), 4, (12, 16))
    assert tc.dtype == torch.int64 and to.dtype == torch.float64 and tuple(tc.shape) == (3, 3, 2)
    np.testing.assert_array_equal(tc.reshape(-1, 2).numpy(), cells)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 8), st.integers(1, 70), st.integers(1, 70), st.integers(0, 2**31 - 1))
def test_nearest_cells_is_the_nearest_centre_and_inverts(s, H, W, seed):
    rng = np.random.default_rng(seed)
    uv = np.stack([rng.uniform(-0.5, W - 0.5, 30), rng.uniform(-0.5, H - 0.5, 30)], axis=1)
    h, w = heatmap_shape((H, W), s)
    cells, offsets = nearest_cells(uv, s, (h, w))
    assert np.all((cells >= 0) & (cells < [w, h]))
    np.testing.assert_allclose(cell_to_pixel(cells + offsets, s), uv, atol=1e-9)
    # the nearest of all cell centres (j s, i s) of the heatmap, per axis (ties go up)
    centres_u, centres_v = np.arange(w) * s, np.arange(h) * s
    du = np.abs(uv[:, :1] - centres_u[None])
    dv = np.abs(uv[:, 1:] - centres_v[None])
    assert np.all(du[np.arange(30), cells[:, 0]] <= du.min(axis=1) + 1e-9)
    assert np.all(dv[np.arange(30), cells[:, 1]] <= dv.min(axis=1) + 1e-9)
    assert np.all(np.abs(offsets) <= 1.0)


def test_cells_follow_intrinsics_divided_by_the_stride():
    """The heatmap is the image sampled every s pixels from pixel 0: its camera is K / s (not
    CameraIntrinsics.scaled(1 / s), which is a resized image with the half-pixel shift)."""
    cam = CameraIntrinsics.from_fov(64, 48, 50.0)
    s = 4
    cam_s = CameraIntrinsics(fx=cam.fx / s, fy=cam.fy / s, cx=cam.cx / s, cy=cam.cy / s, width=16, height=12)
    rng = np.random.default_rng(0)
    pts = np.stack([rng.uniform(-0.2, 0.2, 20), rng.uniform(-0.15, 0.15, 20), rng.uniform(0.5, 1.0, 20)], 1)
    np.testing.assert_allclose(pixel_to_cell(cam.project(pts), s), cam_s.project(pts), atol=1e-12)
    assert not np.allclose(pixel_to_cell(cam.project(pts), s), cam.scaled(1 / s).project(pts), atol=1e-3)


def test_stride_2_same_padded_convolution_samples_pixel_2j():
    """Why u = j s: a 3x3 stride-2 conv with padding 1 centres output cell (i, j) on input (2i, 2j)."""
    image = torch.arange(7 * 9, dtype=torch.float64).reshape(1, 1, 7, 9)
    centre_tap = torch.zeros(1, 1, 3, 3, dtype=torch.float64)
    centre_tap[0, 0, 1, 1] = 1.0
    out = F.conv2d(image, centre_tap, stride=2, padding=1)
    assert tuple(out.shape[-2:]) == heatmap_shape((7, 9), 2)
    torch.testing.assert_close(out, image[..., ::2, ::2], rtol=0, atol=0)


# --------------------------------------------------------------------------- targets
def render_naive(keypoints, mask, image_size, stride, radius):
    """Cell by cell from the equations: max over keypoints of the windowed Gaussian at the nearest cell."""
    h, w = heatmap_shape(image_size, stride)
    sigma = (2 * radius + 1) / 6
    out = np.zeros((len(keypoints), 1, h, w))
    for b, (kps, ms) in enumerate(zip(keypoints, mask, strict=True)):
        for (u, v), m in zip(kps, ms, strict=True):
            if not m:
                continue
            cj = min(max(math.floor(u / stride + 0.5), 0), w - 1)
            ci = min(max(math.floor(v / stride + 0.5), 0), h - 1)
            for i in range(h):
                for j in range(w):
                    if abs(i - ci) <= radius and abs(j - cj) <= radius:
                        g = math.exp(-((j - cj) ** 2 + (i - ci) ** 2) / (2 * sigma**2))
                        out[b, 0, i, j] = max(out[b, 0, i, j], g)
    return out


def test_render_peak_is_one_at_nearest_cell_with_centernet_gaussian():
    kp = torch.tensor([[[21.3, 14.8]]])  # u / 4 = 5.325 -> column 5, v / 4 = 3.7 -> row 4
    hm = render_heatmap_targets(kp, torch.ones(1, 1, dtype=torch.bool), (64, 96), 4, radius=2)
    assert DEFAULT_RADIUS == 2
    assert hm.shape == (1, 1, 16, 24) and hm.dtype == torch.float32
    assert hm[0, 0, 4, 5] == 1.0 and int((hm == 1).sum()) == 1
    sigma = 5 / 6
    assert float(hm[0, 0, 4, 6]) == pytest.approx(math.exp(-1 / (2 * sigma**2)), rel=1e-6)
    assert float(hm[0, 0, 6, 7]) == pytest.approx(math.exp(-8 / (2 * sigma**2)), rel=1e-5)
    assert float(hm[0, 0, 7, 5]) == 0.0  # outside the (2r+1)^2 window
    assert int((hm > 0).sum()) == 25


@pytest.mark.parametrize(("image_size", "stride", "radius"), [((48, 64), 4, 2), ((61, 83), 4, 3), ((37, 50), 8, 1)])
def test_render_matches_naive_reference(image_size, stride, radius):
    H, W = image_size
    g = torch.Generator().manual_seed(stride + radius)
    kp = torch.stack([torch.rand(2, 6, generator=g) * W - 0.5, torch.rand(2, 6, generator=g) * H - 0.5], -1).double()
    kp[0, 5] = kp[0, 4]  # a duplicate
    kp[1, 0] = torch.tensor([W - 0.51, H - 0.51])  # the last half-cell at the bottom-right border
    mask = torch.ones(2, 6, dtype=torch.bool)
    mask[1, 3:] = False
    hm = render_heatmap_targets(kp, mask, image_size, stride, radius=radius)
    ref = render_naive(kp.tolist(), mask.tolist(), image_size, stride, radius)
    np.testing.assert_allclose(hm.numpy(), ref, rtol=0, atol=1e-15)
    cells, _ = nearest_cells(kp, stride, heatmap_shape(image_size, stride))
    peaks = hm[0, 0][cells[0, :, 1], cells[0, :, 0]]
    assert torch.all(peaks == 1.0)


def test_render_overlap_is_elementwise_max_and_mask_drops_padding():
    kp = torch.tensor([[[20.0, 16.0], [28.0, 16.0], [1e9, math.nan]]], dtype=torch.float64)
    mask = torch.tensor([[True, True, False]])
    hm = render_heatmap_targets(kp, mask, (64, 96), 4)
    one = [render_heatmap_targets(kp[:, i : i + 1], mask[:, i : i + 1], (64, 96), 4) for i in range(2)]
    torch.testing.assert_close(hm, torch.maximum(*one), rtol=0, atol=0)
    assert hm.dtype == torch.float64 and int((hm == 1).sum()) == 2
    empty = render_heatmap_targets(kp, torch.zeros(1, 3, dtype=torch.bool), (64, 96), 4)
    assert torch.equal(empty, torch.zeros_like(empty))
    none = render_heatmap_targets(torch.zeros(2, 0, 2), torch.zeros(2, 0, dtype=torch.bool), (64, 96), 4)
    assert none.shape == (2, 1, 16, 24) and float(none.sum()) == 0.0


def test_render_border_and_bad_keypoints():
    # W = 67: 17 columns (centres 0..64); u = 66 rounds to column 17 -> drawn in the last one
    hm = render_heatmap_targets(torch.tensor([[[66.0, 0.0]]]), torch.ones(1, 1, dtype=torch.bool), (5, 67), 4)
    assert hm.shape == (1, 1, 2, 17) and hm[0, 0, 0, 16] == 1.0
    mask = torch.ones(1, 1, dtype=torch.bool)
    with pytest.raises(FieldError, match="outside the 64x96 image"):
        render_heatmap_targets(torch.tensor([[[96.0, 3.0]]]), mask, (64, 96), 4)
    with pytest.raises(NonFiniteError, match="keypoints"):
        render_heatmap_targets(torch.tensor([[[math.nan, 3.0]]]), mask, (64, 96), 4)
    with pytest.raises(ShapeError, match="keypoint_mask"):
        render_heatmap_targets(torch.zeros(1, 2, 2), mask, (64, 96), 4)
    with pytest.raises(ConfigError, match="radius"):
        render_heatmap_targets(torch.zeros(1, 1, 2), mask, (64, 96), 4, radius=-1)


def test_as_keypoint_mask():
    assert as_keypoint_mask(torch.tensor([[1, 0]]), (1, 2), "m").tolist() == [[True, False]]
    with pytest.raises(FieldError, match="m: expected booleans"):
        as_keypoint_mask(torch.tensor([[2, 0]]), (1, 2), "m")
    with pytest.raises(ShapeError, match=r"m: expected shape \(1, 3\)"):
        as_keypoint_mask(torch.ones(1, 2, dtype=torch.bool), (1, 3), "m")


def test_docstring_examples():
    import doctest

    import graspkit.data.heatmaps as mod

    assert doctest.testmod(mod).failed == 0


@settings(max_examples=30, deadline=None)
@given(s=st.integers(1, 9), H=st.integers(1, 40), W=st.integers(1, 40), seed=st.integers(0, 2**16))
def test_instance_at_cells_reads_each_cells_centre_pixel(s, H, W, seed):
    """Cell (i, j) takes the id of pixel (u, v) = (j s, i s); the grid is the heatmap's."""
    ids = torch.randint(-1, 4, (2, H, W), generator=torch.Generator().manual_seed(seed))
    cells = instance_at_cells(ids, s)
    assert tuple(cells.shape) == (2, *heatmap_shape((H, W), s))
    for i in range(cells.shape[1]):
        for j in range(cells.shape[2]):
            assert torch.equal(cells[:, i, j], ids[:, i * s, j * s])
    centres = cell_to_pixel(torch.tensor([[float(cells.shape[2] - 1), float(cells.shape[1] - 1)]]), s)[0]
    assert centres[0] <= W - 1 and centres[1] <= H - 1  # the last cell's centre is inside the image


def test_instance_at_cells_rejects_bad_input():
    with pytest.raises(ShapeError):
        instance_at_cells(torch.zeros(5, dtype=torch.int64), 4)
    with pytest.raises(FieldError):
        instance_at_cells(torch.zeros(4, 4), 2)
    with pytest.raises(ConfigError):
        instance_at_cells(torch.zeros(4, 4, dtype=torch.int64), 0)

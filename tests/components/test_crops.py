"""Keypoint crops: the roi_align box convention (exact pixel reproduction), sub-pixel sampling
positions, "clip" and "pad" borders, routing by batch index, one vectorised call, gradients."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.components import crops as crops_mod
from graspkit.components.crops import keypoint_crop_boxes, keypoint_crops
from graspkit.core.errors import FieldError, NonFiniteError, ShapeError

H, W = 20, 24


def coordinate_image(dtype=torch.float64) -> torch.Tensor:
    """``(1, 2, H, W)``: channel 0 holds each pixel's ``u``, channel 1 its ``v``."""
    v, u = torch.meshgrid(torch.arange(H, dtype=dtype), torch.arange(W, dtype=dtype), indexing="ij")
    return torch.stack([u, v])[None]


def random_image(seed: int, B: int = 1, C: int = 3, dtype=torch.float64) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(B, C, H, W, generator=g, dtype=dtype) + 0.5  # strictly positive: zeros mean "outside"


def crop_naive(image: np.ndarray, u: int, v: int, r: int) -> np.ndarray:
    """Window ``[u-r, u+r] x [v-r, v+r]`` of a ``(C, H, W)`` image, zero outside it."""
    C, h, w = image.shape
    out = np.zeros((C, 2 * r + 1, 2 * r + 1))
    for i in range(2 * r + 1):
        for j in range(2 * r + 1):
            y, x = v - r + i, u - r + j
            if 0 <= y < h and 0 <= x < w:
                out[:, i, j] = image[:, y, x]
    return out


def kp(*uv: float, dtype=torch.float64) -> torch.Tensor:
    return torch.tensor(uv, dtype=dtype).reshape(-1, 2)


class TestExactness:
    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_out_size_2r_plus_1_reproduces_pixels(self, dtype):
        image = random_image(0, dtype=dtype)
        r = 3
        keypoints = kp(5, 4, 12, 9, 20, 16)
        out = keypoint_crops(image, keypoints, torch.zeros(3, dtype=torch.long), radius=r, out_size=2 * r + 1)
        assert out.shape == (3, 3, 7, 7) and out.dtype == dtype
        for k, (u, v) in enumerate([(5, 4), (12, 9), (20, 16)]):
            assert torch.equal(out[k], image[0, :, v - r : v + r + 1, u - r : u + r + 1])  # row = +v, col = +u

    def test_coordinate_image_gives_the_window(self):
        out = keypoint_crops(coordinate_image(), kp(7, 11), torch.tensor([0]), radius=2, out_size=5)
        np.testing.assert_array_equal(out[0, 0, 0], np.arange(5, 10))  # u across columns
        np.testing.assert_array_equal(out[0, 1, :, 0], np.arange(9, 14))  # v down rows

    @pytest.mark.parametrize("out_size", [3, 8, 112])
    def test_subpixel_sample_positions(self, out_size):
        # On an image linear in (u, v), bilinear sampling returns the sample position itself:
        # cell j samples x1 + (j + 0.5) (x2 - x1) / out_size, x1 = u - r - 0.5, x2 = u + r + 0.5.
        u, v, r = 9.3, 8.75, 4
        out = keypoint_crops(coordinate_image(), kp(u, v), torch.tensor([0]), radius=r, out_size=out_size)
        j = np.arange(out_size)
        side = 2 * r + 1
        np.testing.assert_allclose(out[0, 0, 0].numpy(), u - r - 0.5 + (j + 0.5) * side / out_size, atol=1e-12)
        np.testing.assert_allclose(out[0, 1, :, 0].numpy(), v - r - 0.5 + (j + 0.5) * side / out_size, atol=1e-12)

    def test_boxes(self):
        boxes = keypoint_crop_boxes(kp(0, 10, 23, 19, 10.5, 5), radius=3, height=H, width=W, border="clip")
        expected = [[-0.5, 6.5, 3.5, 13.5], [19.5, 15.5, 23.5, 19.5], [7.0, 1.5, 14.0, 8.5]]
        np.testing.assert_array_equal(boxes.numpy(), expected)
        padded = keypoint_crop_boxes(kp(0, 10), radius=3, height=H, width=W, border="pad")
        np.testing.assert_array_equal(padded.numpy(), [[-3.5, 6.5, 3.5, 13.5]])


class TestBorders:
    def test_clip_corner_is_the_visible_part(self):
        image = random_image(1)
        out = keypoint_crops(image, kp(0, 0), torch.tensor([0]), radius=2, out_size=3, border="clip")
        assert torch.equal(out[0], image[0, :, 0:3, 0:3])  # box [-0.5, 2.5]^2: 3x3 visible pixels

    def test_clip_stretches_a_shorter_window(self):
        # keypoint (1, 10), r = 3: u-box [-0.5, 4.5] (5 px), v-box [6.5, 13.5] (7 px), out 7.
        out = keypoint_crops(coordinate_image(), kp(1, 10), torch.tensor([0]), radius=3, out_size=7, border="clip")
        j = np.arange(7)
        u_samples = -0.5 + (j + 0.5) * 5 / 7
        np.testing.assert_allclose(out[0, 0, 3].numpy(), np.clip(u_samples, 0, None), atol=1e-12)  # edge replicated
        np.testing.assert_array_equal(out[0, 1, :, 0].numpy(), np.arange(7, 14))
        image = random_image(2)
        clipped = keypoint_crops(image, kp(1, 10, 23, 0), torch.tensor([0, 0]), radius=3, out_size=7)
        assert (clipped > 0).all()  # no value from outside the image

    def test_pad_keeps_the_window_with_zeros_outside(self):
        image = random_image(3)
        out = keypoint_crops(image, kp(1, 10, 22, 18), torch.tensor([0, 0]), radius=3, out_size=7, border="pad")
        np.testing.assert_array_equal(out[0].numpy(), crop_naive(image[0].numpy(), 1, 10, 3))
        np.testing.assert_array_equal(out[1].numpy(), crop_naive(image[0].numpy(), 22, 18, 3))
        assert (out[0, :, :, :2] == 0).all() and (out[0, :, :, 2:] > 0).all()

    @settings(max_examples=30, deadline=None)
    @given(
        u=st.integers(0, W - 1),
        v=st.integers(0, H - 1),
        r=st.integers(0, 6),
        border=st.sampled_from(["clip", "pad"]),
    )
    def test_pad_matches_naive_and_clip_at_interior(self, u, v, r, border):
        image = random_image(4)
        out = keypoint_crops(image, kp(u, v), torch.tensor([0]), radius=r, out_size=2 * r + 1, border=border)
        naive = crop_naive(image[0].numpy(), u, v, r)
        interior = r <= u < W - r and r <= v < H - r
        if border == "pad" or interior:
            np.testing.assert_array_equal(out[0].numpy(), naive)
        else:
            assert (out[0] > 0).all()  # clip: the window shrank, every sample is inside the image


class TestBatching:
    def test_batch_index_routes_to_the_right_image(self):
        images = random_image(5, B=2)
        keypoints = kp(6, 6, 6, 6, 15, 12)
        index = torch.tensor([1, 0, 1])
        out = keypoint_crops(images, keypoints, index, radius=2, out_size=5)
        assert torch.equal(out[0], images[1, :, 4:9, 4:9])
        assert torch.equal(out[1], images[0, :, 4:9, 4:9])
        assert torch.equal(out[2], images[1, :, 10:15, 13:18])
        assert not torch.equal(out[0], out[1])

    def test_one_roi_align_call(self, monkeypatch):
        calls = []
        original = crops_mod.roi_align

        def counting(*args, **kwargs):
            calls.append(args[1].shape)
            return original(*args, **kwargs)

        monkeypatch.setattr(crops_mod, "roi_align", counting)
        keypoint_crops(random_image(6, B=2), kp(3, 3, 9, 9, 12, 5, 20, 1), torch.tensor([0, 1, 1, 0]), radius=4)
        assert calls == [torch.Size([4, 5])]

    def test_no_keypoints(self):
        out = keypoint_crops(random_image(7, C=6), kp(), torch.zeros(0, dtype=torch.long), radius=3, out_size=16)
        assert out.shape == (0, 6, 16, 16)

    def test_default_out_size_is_112(self):
        out = keypoint_crops(random_image(8, C=6), kp(10, 10), torch.tensor([0]), radius=5)
        assert out.shape == (1, 6, 112, 112)

    def test_gradcheck_wrt_maps(self):
        maps = torch.rand(2, 2, 6, 7, dtype=torch.float64, requires_grad=True)
        keypoints = kp(2.3, 1.6, 0.0, 5.0, 6.2, 3.1)

        def f(m):
            return keypoint_crops(m, keypoints, torch.tensor([0, 1, 1]), radius=1, out_size=4, border="pad")

        assert torch.autograd.gradcheck(f, (maps,))


class TestBadInput:
    def test_raises(self):
        image = random_image(9)
        one = torch.tensor([0])
        with pytest.raises(FieldError, match="outside"):
            keypoint_crops(image, kp(W - 0.5, 3), one, radius=2)
        with pytest.raises(FieldError, match="outside"):
            keypoint_crops(image, kp(3, -0.6), one, radius=2)
        with pytest.raises(NonFiniteError, match="keypoints"):
            keypoint_crops(image, kp(float("nan"), 3), one, radius=2)
        with pytest.raises(FieldError, match="batch_index"):
            keypoint_crops(image, kp(3, 3), torch.tensor([1]), radius=2)
        with pytest.raises(FieldError, match="integer"):
            keypoint_crops(image, kp(3, 3), torch.tensor([0.0]), radius=2)
        with pytest.raises(ShapeError, match="batch_index"):
            keypoint_crops(image, kp(3, 3), torch.tensor([0, 0]), radius=2)
        with pytest.raises(ShapeError, match="keypoints"):
            keypoint_crops(image, torch.zeros(1, 3), one, radius=2)
        with pytest.raises(ShapeError, match="maps"):
            keypoint_crops(image[0], kp(3, 3), one, radius=2)
        for radius in (-1, 2.5, True):
            with pytest.raises(FieldError, match="radius"):
                keypoint_crops(image, kp(3, 3), one, radius=radius)
        with pytest.raises(FieldError, match="out_size"):
            keypoint_crops(image, kp(3, 3), one, radius=2, out_size=0)
        with pytest.raises(FieldError, match="border"):
            keypoint_crops(image, kp(3, 3), one, radius=2, border="reflect")

"""graspkit.core.camera: CameraIntrinsics validation, K / K_inv, from_K / from_fov, project /
unproject, contains() border convention, depth_to_points and scaled().

Conventions pinned here: OpenCV camera (x right, y down, z forward), pixel (u, v) = (column,
row), the centre of the top-left pixel is (0, 0) so the image spans [-0.5, W - 0.5), depth =
camera z.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import CameraModelError, NonFiniteError, ParameterError, ShapeError

PROPS = settings(max_examples=30, deadline=None)
seeds = st.integers(0, 2**32 - 1)

VALID = {"fx": 500.0, "fy": 450.0, "cx": 160.0, "cy": 120.0, "width": 320, "height": 240}


@pytest.fixture
def cam() -> CameraIntrinsics:
    return CameraIntrinsics(fx=500.0, fy=500.0, cx=160.0, cy=120.0, width=320, height=240)


@pytest.fixture
def odd_cam() -> CameraIntrinsics:
    """A small camera with unequal focal lengths and an off-centre principal point."""
    return CameraIntrinsics(fx=6.0, fy=4.5, cx=2.25, cy=1.75, width=7, height=5)


def random_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points in front of the camera (z in [0.2, 3] m)."""
    return np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(0.2, 3.0, n)])


# ------------------------------------------------------------------------------ validation
class TestValidation:
    @pytest.mark.parametrize(
        ("field", "value"),
        [
            ("fx", 0.0),
            ("fx", -500.0),
            ("fy", 0.0),
            ("fx", math.nan),
            ("fy", math.nan),
            ("fx", math.inf),
            ("cx", math.nan),
            ("cy", math.inf),
            ("width", 0),
            ("height", -1),
            ("width", 320.5),
        ],
    )
    def test_bad_value_names_the_field(self, field, value):
        # a graspkit error (CameraModelError, or InputTypeError for a non-integer size), also a ValueError
        with pytest.raises(ParameterError, match=rf"CameraIntrinsics: {field}: ") as info:
            CameraIntrinsics(**{**VALID, field: value})
        assert isinstance(info.value, ValueError)
        assert ";" not in str(info.value)  # exactly one problem reported

    def test_unknown_field_forbidden(self):
        with pytest.raises(CameraModelError, match="skew"):
            CameraIntrinsics(**VALID, skew=0.0)

    def test_frozen(self, cam):
        with pytest.raises(ValidationError):
            cam.fx = 1.0


# -------------------------------------------------------------------------------- K matrices
class TestK:
    def test_layout(self):
        cam = CameraIntrinsics(**VALID)
        np.testing.assert_array_equal(cam.K, [[500.0, 0.0, 160.0], [0.0, 450.0, 120.0], [0.0, 0.0, 1.0]])
        assert cam.K.dtype == np.float64

    def test_inverse(self, odd_cam):
        np.testing.assert_allclose(odd_cam.K @ odd_cam.K_inv, np.eye(3), atol=1e-15)
        np.testing.assert_allclose(odd_cam.K_inv @ odd_cam.K, np.eye(3), atol=1e-15)
        np.testing.assert_allclose(odd_cam.K_inv, np.linalg.inv(odd_cam.K), atol=1e-15)

    @pytest.mark.parametrize("as_torch", [False, True])
    def test_from_K_round_trip(self, as_torch):
        cam = CameraIntrinsics(**VALID)
        K = torch.as_tensor(cam.K, dtype=torch.float32) if as_torch else cam.K
        assert CameraIntrinsics.from_K(K, 320, 240) == cam

    @pytest.mark.parametrize(
        ("row", "col", "value"), [(0, 1, 1.5), (1, 0, 0.1), (2, 0, 1e-3), (2, 1, 2.0), (2, 2, 2.0)]
    )
    def test_from_K_rejects_skew_and_bad_bottom_row(self, row, col, value):
        K = CameraIntrinsics(**VALID).K
        K[row, col] = value
        with pytest.raises(ShapeError, match=r"K: expected \[\[fx,0,cx\],\[0,fy,cy\],\[0,0,1\]\]"):
            CameraIntrinsics.from_K(K, 320, 240)

    @pytest.mark.parametrize("shape", [(3, 4), (4, 4), (9,), (1, 3, 3)])
    def test_from_K_rejects_bad_shapes(self, shape):
        with pytest.raises(ShapeError, match=r"K: expected shape \(3, 3\)"):
            CameraIntrinsics.from_K(np.zeros(shape), 320, 240)

    def test_from_fov_hand_example(self):
        # 90 deg vertical FOV over 240 rows: f = 120 / tan(45 deg) = 120; centre of the
        # pixel grid at ((W - 1) / 2, (H - 1) / 2)
        cam = CameraIntrinsics.from_fov(320, 240, 90.0)
        assert cam.fx == pytest.approx(120.0) and cam.fy == pytest.approx(120.0)
        assert (cam.cx, cam.cy) == (159.5, 119.5)
        assert (cam.width, cam.height) == (320, 240)
        assert CameraIntrinsics.from_fov(320, 240, 60.0).fy == pytest.approx(120.0 / math.tan(math.radians(30.0)))

    def test_from_fov_edges(self):
        """A ray at half the vertical FOV above the axis hits the top image edge, v = -0.5."""
        cam = CameraIntrinsics.from_fov(64, 48, 50.0)
        half = math.radians(25.0)
        top = cam.project(np.array([0.0, -math.tan(half), 1.0]))
        bottom = cam.project(np.array([0.0, math.tan(half), 1.0]))
        np.testing.assert_allclose(top, [cam.cx, -0.5], atol=1e-12)
        np.testing.assert_allclose(bottom, [cam.cx, cam.height - 0.5], atol=1e-12)


# --------------------------------------------------------------------------------- project
class TestProject:
    def test_hand_examples(self, cam):
        # u = fx x / z + cx = 500 * 0.1 / 1 + 160 = 210; v = cy = 120
        np.testing.assert_allclose(cam.project(np.array([0.1, 0.0, 1.0])), [210.0, 120.0])
        # x right, y down: a point up-left of the axis lands up-left of the principal point
        np.testing.assert_allclose(cam.project(np.array([-0.2, -0.06, 2.0])), [110.0, 105.0])

    def test_with_depth_returns_camera_z(self, cam):
        uv, z = cam.project_with_depth(np.array([[0.1, 0.2, 1.5], [0.0, 0.0, 0.25]]))
        np.testing.assert_allclose(z, [1.5, 0.25])
        np.testing.assert_allclose(uv[1], [160.0, 120.0])

    def test_vs_naive_K(self, odd_cam):
        rng = np.random.default_rng(0)
        P = random_points(rng, 10)
        uv = odd_cam.project(P)
        for i in range(10):
            h = odd_cam.K @ P[i]
            np.testing.assert_allclose(uv[i], h[:2] / h[2], rtol=1e-14)

    @pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
    def test_backends_and_batches(self, backend, cam, batch):
        rng = np.random.default_rng(1)
        P = random_points(rng, max(1, int(np.prod(batch, dtype=int)))).reshape(*batch, 3)
        uv, z = cam.project_with_depth(backend(P))
        backend.assert_native(uv)
        backend.assert_native(z)
        assert tuple(uv.shape) == (*batch, 2)
        assert tuple(z.shape) == batch
        ref_uv, ref_z = cam.project_with_depth(P)
        backend.assert_close(uv, ref_uv, scale=5)  # pixels up to ~2.7e3: float32 rounding ~1e-7 relative
        backend.assert_close(z, ref_z)

    def test_bad_shape(self, cam):
        with pytest.raises(ShapeError, match=r"points: expected shape \(\.\.\., 3\), got \(4, 2\)"):
            cam.project(np.zeros((4, 2)))

    @PROPS
    @given(seed=seeds)
    def test_unproject_project_round_trip(self, seed):
        cam = CameraIntrinsics(**VALID)
        P = random_points(np.random.default_rng(seed), 16)
        uv, z = cam.project_with_depth(P)
        np.testing.assert_allclose(cam.unproject(uv, z), P, atol=1e-12)

    @PROPS
    @given(seed=seeds)
    def test_project_unproject_round_trip(self, seed):
        cam = CameraIntrinsics(**VALID)
        rng = np.random.default_rng(seed)
        uv = rng.uniform([-0.5, -0.5], [cam.width - 0.5, cam.height - 0.5], size=(16, 2))
        d = rng.uniform(0.1, 4.0, size=16)
        P = cam.unproject(uv, d)
        np.testing.assert_allclose(P[:, 2], d)  # depth is camera z, not the ray length
        np.testing.assert_allclose(cam.project(P), uv, atol=1e-10)

    def test_numpy_and_torch_agree(self, cam):
        P = random_points(np.random.default_rng(2), 8)
        uv_t = cam.project(torch.as_tensor(P))
        np.testing.assert_allclose(uv_t.numpy(), cam.project(P), rtol=1e-15)
        back = cam.unproject(uv_t, torch.as_tensor(P[:, 2]))
        assert isinstance(back, torch.Tensor)
        np.testing.assert_allclose(back.numpy(), P, atol=1e-12)

    def test_gradcheck(self, odd_cam):
        P = torch.tensor(random_points(np.random.default_rng(3), 4), dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(odd_cam.project, (P,))
        uv = torch.tensor([[1.0, 2.0], [-0.3, 4.1]], dtype=torch.float64, requires_grad=True)
        d = torch.tensor([0.5, 2.0], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(odd_cam.unproject, (uv, d))


class TestUnproject:
    def test_hand_example(self, cam):
        np.testing.assert_allclose(cam.unproject(np.array([210.0, 120.0]), 1.0), [0.1, 0.0, 1.0])
        np.testing.assert_allclose(cam.unproject(np.array([[110.0, 105.0]]), np.array([2.0])), [[-0.2, -0.06, 2.0]])

    def test_rejects_nan_pixels(self, cam):
        pixels = np.array([[1.0, 2.0], [np.nan, 3.0]])
        with pytest.raises(NonFiniteError, match=r"pixels: contains NaN or inf at batch indices \[1\]"):
            cam.unproject(pixels, np.ones(2))

    def test_rejects_nan_depth(self, backend, cam):
        with pytest.raises(NonFiniteError, match=r"depth: contains NaN or inf at batch indices \[2\]"):
            cam.unproject(backend(np.zeros((3, 2))), backend([1.0, 1.0, np.nan]))

    @pytest.mark.parametrize(("pix_shape", "depth_shape"), [((4, 2), (3,)), ((4, 2), (4, 1)), ((2, 3, 2), (3,))])
    def test_rejects_mismatched_depth(self, cam, pix_shape, depth_shape):
        with pytest.raises(ShapeError, match="depth: expected shape"):
            cam.unproject(np.zeros(pix_shape), np.ones(depth_shape))

    def test_rejects_bad_pixel_shape(self, cam):
        with pytest.raises(ShapeError, match="pixels"):
            cam.unproject(np.zeros((4, 3)), np.ones(4))

    def test_output_backend(self, backend, cam):
        P = cam.unproject(backend([[10.0, 20.0]]), backend([1.5]))
        backend.assert_native(P)
        backend.assert_close(P, [[(10.0 - 160.0) / 500.0 * 1.5, (20.0 - 120.0) / 500.0 * 1.5, 1.5]], scale=4)


# -------------------------------------------------------------------------------- contains
class TestContains:
    def test_border_convention(self):
        cam = CameraIntrinsics(fx=10.0, fy=10.0, cx=1.5, cy=1.0, width=4, height=3)
        inside = np.array([[0.0, 0.0], [3.0, 2.0], [-0.5, -0.5], [3.4999, 2.4999], [1.5, 1.0]])
        outside = np.array([[-0.5001, 0.0], [0.0, -0.5001], [3.5, 0.0], [0.0, 2.5], [4.0, 1.0]])
        assert cam.contains(inside).all()
        assert not cam.contains(outside).any()

    def test_margin_shrinks_every_side(self):
        cam = CameraIntrinsics(fx=10.0, fy=10.0, cx=1.5, cy=1.0, width=4, height=3)
        px = np.array([[0.0, 1.0], [0.5, 1.0], [3.0, 1.0], [2.4999, 1.0], [1.0, 0.0], [1.0, 0.5], [1.0, 1.4999]])
        np.testing.assert_array_equal(cam.contains(px, margin=1.0), [False, True, False, True, False, True, True])

    def test_batch_and_torch(self, cam):
        px = np.array([[[0.0, 0.0], [319.6, 0.0], [100.0, 239.0]], [[-1.0, 5.0], [5.0, 5.0], [5.0, 240.0]]])
        expected = np.array([[True, False, True], [False, True, False]])
        np.testing.assert_array_equal(cam.contains(px), expected)
        got = cam.contains(torch.as_tensor(px))
        assert isinstance(got, torch.Tensor) and got.dtype == torch.bool
        np.testing.assert_array_equal(got.numpy(), expected)


# ------------------------------------------------------------------------------ pixel_rays
class TestPixelRays:
    def test_hand_worked(self, odd_cam):
        rays = odd_cam.pixel_rays()
        assert rays.shape == (5, 7, 3) and rays.dtype == np.float64
        # row v = 1, column u = 4: ((4 - 2.25) / 6, (1 - 1.75) / 4.5, 1)
        np.testing.assert_allclose(rays[1, 4], [1.75 / 6.0, -0.75 / 4.5, 1.0], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(rays[..., 2], 1.0)

    def test_is_K_inv_times_pixel_centres_and_projects_back(self, odd_cam):
        ref = np.zeros((5, 7, 3))
        for v in range(odd_cam.height):
            for u in range(odd_cam.width):
                ref[v, u] = odd_cam.K_inv @ [u, v, 1.0]
        rays = odd_cam.pixel_rays()
        np.testing.assert_allclose(rays, ref, rtol=0, atol=1e-15)
        vv, uu = np.mgrid[0:5, 0:7]
        np.testing.assert_allclose(odd_cam.project(2.5 * rays), np.stack([uu, vv], axis=-1), atol=1e-12)


# --------------------------------------------------------------------------- depth_to_points
class TestDepthToPoints:
    def test_vs_per_pixel_loop(self, backend, odd_cam):
        depth = np.random.default_rng(4).uniform(0.3, 2.0, size=(odd_cam.height, odd_cam.width))
        depth[1, 3] = 0.0  # invalid pixel -> the origin
        pts = odd_cam.depth_to_points(backend(depth))
        backend.assert_native(pts)
        assert tuple(pts.shape) == (5, 7, 3)
        ref = np.zeros((5, 7, 3))
        for v in range(odd_cam.height):
            for u in range(odd_cam.width):
                d = depth[v, u]
                ref[v, u] = [(u - odd_cam.cx) * d / odd_cam.fx, (v - odd_cam.cy) * d / odd_cam.fy, d]
        backend.assert_close(pts, ref, scale=4)
        np.testing.assert_array_equal(np.asarray(pts[1, 3]), [0.0, 0.0, 0.0])

    def test_row_major_pixels_project_back(self, odd_cam):
        depth = np.full((5, 7), 1.25)
        pts = odd_cam.depth_to_points(depth)
        uv = odd_cam.project(pts)
        vv, uu = np.mgrid[0:5, 0:7]
        np.testing.assert_allclose(uv, np.stack([uu, vv], axis=-1), atol=1e-12)

    @pytest.mark.parametrize("shape", [(7, 5), (5, 7, 1), (35,)])
    def test_bad_shape(self, odd_cam, shape):
        with pytest.raises(ShapeError, match=r"depth: expected shape \(5, 7\)"):
            odd_cam.depth_to_points(np.ones(shape))


# ---------------------------------------------------------------------------------- scaled
class TestScaled:
    @pytest.mark.parametrize("factor", [2.0, 0.5, 0.25, 3.0])
    def test_projections_follow_the_resized_image(self, odd_cam, factor):
        """Resizing maps the continuous pixel coordinate x to (x + 0.5) * f - 0.5 (pixel
        centres at integers, image edges at -0.5 and W - 0.5)."""
        cam = CameraIntrinsics(**VALID)
        small = cam.scaled(factor)
        assert (small.width, small.height) == (round(320 * factor), round(240 * factor))
        P = random_points(np.random.default_rng(5), 20)
        np.testing.assert_allclose(small.project(P), (cam.project(P) + 0.5) * factor - 0.5, atol=1e-10)

    def test_image_edges_map_to_image_edges(self):
        cam = CameraIntrinsics(**VALID)
        big = cam.scaled(2.0)
        # the ray through the original right/bottom edge hits the resized image's edge
        edge = cam.unproject(np.array([cam.width - 0.5, cam.height - 0.5]), 1.0)
        np.testing.assert_allclose(big.project(edge), [big.width - 0.5, big.height - 0.5], atol=1e-10)
        corner = cam.unproject(np.array([-0.5, -0.5]), 1.0)
        np.testing.assert_allclose(big.project(corner), [-0.5, -0.5], atol=1e-10)

    def test_hand_example(self):
        # 2x2 block of pixels 0, 1 -> pixel 0 of the half image: centre 0.5 -> 0
        half = CameraIntrinsics(fx=100.0, fy=100.0, cx=0.5, cy=0.5, width=2, height=2).scaled(0.5)
        assert (half.fx, half.cx, half.cy, half.width, half.height) == (50.0, 0.0, 0.0, 1, 1)

    def test_identity(self, cam):
        assert cam.scaled(1.0) == cam

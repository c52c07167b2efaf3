"""Normal sources and the angular-vMF NLL: hand-worked values, a slow per-pixel reference,
gradients, skipped pixels, the from-depth geometry on an analytic plane and sphere, the
graspkit normal convention (OpenCV camera frame, outward, unit) and plugin registration."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.builtin import normals as normals_plugin
from graspkit.components.normals import (
    COS_SKIP,
    KAPPA_MIN,
    FromDepthNormalSource,
    LearnedNormalSource,
    NoNormalSource,
    NormalSource,
    OracleNormalSource,
    expected_angular_error,
    normal_nll_loss,
    normals_from_depth,
)
from graspkit.core.errors import FieldError, NonFiniteError, ShapeError
from graspkit.registry import Registry


# ----------------------------------------------------------------------------- helpers
def _map(vectors: np.ndarray, dtype=torch.float64) -> torch.Tensor:
    """``(B, H, W, C)`` numpy -> ``(B, C, H, W)`` tensor."""
    return torch.as_tensor(np.moveaxis(np.asarray(vectors, dtype=np.float64), -1, 1), dtype=dtype)


def _random_unit(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    v = rng.normal(size=(*shape, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def nll_naive(pred, kappa, gt, valid, cos_skip=COS_SKIP) -> float:
    """Straight from Bae et al.: mean over valid pixels with |cos| < cos_skip, one pixel at a time."""
    pred, kappa, gt, valid = (np.asarray(a, dtype=np.float64) for a in (pred, kappa, gt, valid))
    B, _, H, W = pred.shape
    total, count = 0.0, 0
    for b in range(B):
        for i in range(H):
            for j in range(W):
                if not valid[b, 0, i, j]:
                    continue
                c = sum(pred[b, k, i, j] * gt[b, k, i, j] for k in range(3))
                if abs(c) >= cos_skip:
                    continue
                k = kappa[b, 0, i, j]
                total += -math.log(k * k + 1.0) + k * math.acos(c) + math.log(1.0 + math.exp(-k * math.pi))
                count += 1
    return total / count if count else 0.0


def _intrinsics(fx=60.0, fy=55.0, cx=30.7, cy=21.2) -> torch.Tensor:
    return torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], dtype=torch.float64)


def _rays(K: torch.Tensor, H: int, W: int) -> torch.Tensor:
    """``(H, W, 3)`` rays ``K^-1 [u, v, 1]`` (z = 1), graspkit pixel convention."""
    v, u = torch.meshgrid(torch.arange(H, dtype=K.dtype), torch.arange(W, dtype=K.dtype), indexing="ij")
    return torch.stack([u, v, torch.ones_like(u)], dim=-1) @ torch.linalg.inv(K).T


def _plane_depth(K, H, W, n, c) -> torch.Tensor:
    """Depth of the plane ``n . X = c``: ``X = d r`` with ``r_z = 1`` gives ``d = c / (n . r)``."""
    return (c / (_rays(K, H, W) @ n))[None, None]


def _sphere_depth(K, H, W, centre, radius) -> tuple[torch.Tensor, torch.Tensor]:
    """Depth (0 off the sphere) and true outward normals ``(X - C) / R`` of the visible side."""
    r = _rays(K, H, W)
    a = (r * r).sum(-1)
    b = r @ centre
    disc = b * b - a * ((centre * centre).sum() - radius**2)
    hit = disc > 0
    t = torch.where(hit, (b - torch.sqrt(disc.clamp_min(0))) / a, torch.zeros_like(a))
    X = t[..., None] * r
    n_true = (X - centre) / radius
    return t[None, None], n_true.permute(2, 0, 1)[None]


# ----------------------------------------------------------------------------- NLL loss
class TestNormalNLL:
    def test_hand_worked_values(self):
        # kappa = 1, theta = pi/2: -log 2 + pi/2 + log(1 + e^-pi) = -0.693147 + 1.570796 + 0.042307
        n = _map([[[[1.0, 0.0, 0.0]]]])
        gt = _map([[[[0.0, 1.0, 0.0]]]])
        loss = normal_nll_loss(n, torch.ones(1, 1, 1, 1, dtype=torch.float64), gt)
        assert float(loss) == pytest.approx(0.9199554002, abs=1e-9)
        # kappa = 2, theta = pi/3: -log 5 + 2 pi/3 + log(1 + e^-2pi) = -1.609438 + 2.094395 + 0.001866
        gt2 = _map([[[[0.5, math.sqrt(3) / 2, 0.0]]]])
        loss2 = normal_nll_loss(n, torch.full((1, 1, 1, 1), 2.0, dtype=torch.float64), gt2)
        assert float(loss2) == pytest.approx(0.4868232, abs=1e-6)
        assert float(loss2) == pytest.approx(-math.log(5) + 2 * math.pi / 3 + math.log1p(math.exp(-2 * math.pi)))

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_matches_naive_reference(self, dtype):
        rng = np.random.default_rng(0)
        B, H, W = 2, 5, 6
        pred, gt = _random_unit(rng, (B, H, W)), _random_unit(rng, (B, H, W))
        gt[0, 1, 2] = pred[0, 1, 2]  # skipped: cos = 1
        gt[1, 3, 3] = -pred[1, 3, 3]  # skipped: cos = -1
        kappa = rng.uniform(0.02, 30.0, size=(B, 1, H, W))
        valid = rng.random((B, 1, H, W)) > 0.3
        args = (_map(pred, dtype), torch.as_tensor(kappa, dtype=dtype), _map(gt, dtype), torch.as_tensor(valid))
        loss = normal_nll_loss(*args)
        assert loss.dtype == dtype
        ref = nll_naive(np.moveaxis(pred, -1, 1), kappa, np.moveaxis(gt, -1, 1), valid)
        assert float(loss) == pytest.approx(ref, rel=1e-5 if dtype == torch.float32 else 1e-12)
        per_pixel = normal_nll_loss(*args, reduction="none")
        assert per_pixel.shape == (B, H, W)
        assert float(per_pixel[0, 1, 2]) == 0.0 and float(per_pixel[1, 3, 3]) == 0.0
        assert float(normal_nll_loss(*args, reduction="sum")) == pytest.approx(float(per_pixel.sum()), rel=1e-6)
        # A (B, H, W) mask means the same as (B, 1, H, W).
        assert float(normal_nll_loss(*args[:3], args[3][:, 0])) == float(loss)

    def test_nll_is_a_normalised_density_on_the_sphere(self):
        # exp(-nll) / (2 pi) integrates to 1 over the sphere: 2 pi * int_0^pi exp(-nll(theta)) / (2 pi) sin theta
        theta = np.linspace(0.0, np.pi, 200001)
        for k in (0.05, 1.0, 7.0, 40.0):
            nll = -np.log(k * k + 1) + k * theta + np.log1p(np.exp(-k * np.pi))
            assert np.trapezoid(np.exp(-nll) * np.sin(theta), theta) == pytest.approx(1.0, abs=1e-6)

    def test_gradcheck(self):
        rng = np.random.default_rng(1)
        raw = torch.tensor(rng.normal(size=(1, 3, 2, 3)), dtype=torch.float64, requires_grad=True)
        raw_kappa = torch.tensor(rng.normal(size=(1, 1, 2, 3)), dtype=torch.float64, requires_grad=True)
        gt = _map(_random_unit(rng, (1, 2, 3)))
        valid = torch.tensor([[[[True, True, False], [True, True, True]]]])

        def f(r, rk):
            return normal_nll_loss(F.normalize(r, dim=1), F.elu(rk) + 1.0 + KAPPA_MIN, gt, valid)

        assert torch.autograd.gradcheck(f, (raw, raw_kappa))

    def test_gradient_of_kappa_and_angle(self):
        # d nll / d kappa = -2k / (k^2 + 1) + theta - pi / (1 + e^{k pi}); d nll / d theta = k
        k0, theta0 = 1.7, 1.1
        kappa = torch.full((1, 1, 1, 1), k0, dtype=torch.float64, requires_grad=True)
        n = _map([[[[math.cos(theta0), math.sin(theta0), 0.0]]]])
        normal_nll_loss(n, kappa, _map([[[[1.0, 0.0, 0.0]]]])).backward()
        expected = -2 * k0 / (k0**2 + 1) + theta0 - math.pi / (1 + math.exp(k0 * math.pi))
        assert float(kappa.grad) == pytest.approx(expected, abs=1e-12)

    def test_skipped_pixels_get_zero_gradient_not_nan(self):
        rng = np.random.default_rng(2)
        pred = _random_unit(rng, (1, 2, 2))
        gt = pred.copy()
        gt[0, 0, 1] = -pred[0, 0, 1]
        gt[0, 1, 1] = _random_unit(rng, ())  # the only used pixel
        gt[0, 0, 0] = pred[0, 0, 0] + np.array([2e-3, 0.0, 0.0])  # |cos| just above 0.999 after normalising
        gt[0, 0, 0] /= np.linalg.norm(gt[0, 0, 0])
        p = _map(pred).requires_grad_(True)
        kappa = torch.full((1, 1, 2, 2), 3.0, dtype=torch.float64, requires_grad=True)
        loss = normal_nll_loss(p, kappa, _map(gt))
        loss.backward()
        used_only = normal_nll_loss(p[..., 1:, 1:], kappa[..., 1:, 1:], _map(gt)[..., 1:, 1:])
        assert float(loss.detach()) == pytest.approx(float(used_only.detach()), abs=1e-12)  # skipped: not in the mean
        assert torch.isfinite(p.grad).all() and torch.isfinite(kappa.grad).all()
        skipped = torch.tensor([[True, True], [True, False]])
        assert (p.grad[0][:, skipped] == 0).all() and (kappa.grad[0, 0][skipped] == 0).all()
        assert (p.grad[0, :, 1, 1] != 0).any() and kappa.grad[0, 0, 1, 1] != 0

    def test_no_used_pixel_gives_zero_not_nan(self):
        n = _map([[[[0.0, 0.0, -1.0]]]]).requires_grad_(True)
        kappa = torch.ones(1, 1, 1, 1, dtype=torch.float64, requires_grad=True)
        loss = normal_nll_loss(n, kappa, n.detach().clone())
        assert float(loss.detach()) == 0.0
        loss.backward()
        assert float(kappa.grad) == 0.0 and (n.grad == 0).all()
        none_valid = torch.zeros(1, 1, 1, 1, dtype=torch.bool)
        assert float(normal_nll_loss(n.detach(), kappa.detach(), _map([[[[1.0, 0.0, 0.0]]]]), none_valid)) == 0

    def test_bad_input_raises(self):
        n = _map([[[[1.0, 0.0, 0.0]]]])
        gt = _map([[[[0.0, 1.0, 0.0]]]])
        k = torch.ones(1, 1, 1, 1, dtype=torch.float64)
        with pytest.raises(FieldError, match="kappa"):
            normal_nll_loss(n, torch.zeros_like(k), gt)
        with pytest.raises(NonFiniteError, match="pred_normals"):
            normal_nll_loss(n * float("nan"), k, gt)
        with pytest.raises(FieldError, match="gt_normals"):
            normal_nll_loss(n, k, 2 * gt)
        normal_nll_loss(n, k, 2 * gt, torch.zeros(1, 1, 1, 1, dtype=bool))  # non-unit but invalid: fine
        with pytest.raises(ShapeError, match="kappa"):
            normal_nll_loss(n, torch.ones(1, 1, 2, 1), gt)
        with pytest.raises(ShapeError, match="pred_normals"):
            normal_nll_loss(n[:, :2], k, gt)
        with pytest.raises(FieldError, match="bool"):
            normal_nll_loss(n, k, gt, torch.ones(1, 1, 1, 1))
        with pytest.raises(FieldError, match="reduction"):
            normal_nll_loss(n, k, gt, reduction="avg")


class TestExpectedAngularError:
    def test_decreasing_with_limits(self):
        k = np.linspace(0.0, 200.0, 40001)
        a = expected_angular_error(k)
        assert np.all(np.diff(a) < 0)
        assert a[0] == pytest.approx(np.pi / 2, abs=1e-15)
        assert a[-1] * k[-1] == pytest.approx(2.0, rel=1e-4)  # ~ 2 / kappa
        t = expected_angular_error(torch.tensor(k))
        np.testing.assert_allclose(t.numpy(), a, rtol=1e-14)

    def test_is_the_mean_angle_of_the_density(self):
        theta = np.linspace(0.0, np.pi, 400001)
        for k in (0.01, 0.5, 2.0, 10.0):
            density = (k * k + 1) / (1 + np.exp(-k * np.pi)) * np.exp(-k * theta) * np.sin(theta)
            mean = np.trapezoid(theta * density, theta)
            assert expected_angular_error(k) == pytest.approx(mean, abs=1e-8)


# ----------------------------------------------------------------------------- learned source
@pytest.fixture(scope="module")
def source() -> LearnedNormalSource:
    torch.manual_seed(0)
    return LearnedNormalSource()


class TestLearnedNormalSource:
    def test_shapes_unit_normals_kappa(self, source):
        image = torch.rand(2, 3, 37, 50)
        out = source({"image": image})
        assert set(out) == {"normals", "kappa"}
        assert out["normals"].shape == (2, 3, 37, 50) and out["kappa"].shape == (2, 1, 37, 50)
        norms = torch.linalg.vector_norm(out["normals"], dim=1)
        torch.testing.assert_close(norms, torch.ones_like(norms))
        assert (out["kappa"] > KAPPA_MIN).all() and torch.isfinite(out["kappa"]).all()

    def test_output_parameterisation(self):
        # Last 1x1 conv forced to a constant: normals = x[:3] / |x[:3]|, kappa = ELU(x[3]) + 1.01.
        src = LearnedNormalSource()
        last = src.head[-1]
        for bias_kappa, want in ((-3.0, math.exp(-3.0) + KAPPA_MIN), (2.0, 3.0 + KAPPA_MIN)):
            with torch.no_grad():
                last.weight.zero_()
                last.bias.copy_(torch.tensor([3.0, 0.0, -4.0, bias_kappa]))
            out = src.predict({"image": torch.rand(1, 3, 9, 11)})
            torch.testing.assert_close(out["normals"][0, :, 4, 5], torch.tensor([0.6, 0.0, -0.8]))
            torch.testing.assert_close(out["kappa"], torch.full((1, 1, 9, 11), want))

    def test_loss_and_training_step(self, source):
        torch.manual_seed(1)
        image = torch.rand(2, 3, 17, 23)
        gt = F.normalize(torch.randn(2, 3, 17, 23), dim=1)
        valid = torch.rand(2, 1, 17, 23) > 0.2
        batch = {"image": image, "normals": gt, "normal_valid": valid}
        out = source(batch)
        loss = source.loss(out, batch)
        ref = normal_nll_loss(out["normals"], out["kappa"], gt, valid)
        assert torch.equal(loss, ref)
        source.zero_grad()
        loss.backward()
        grads = [p.grad for p in source.encoder.parameters() if p.grad is not None]
        assert grads and all(torch.isfinite(g).all() for g in grads)

    def test_predict_restores_mode_and_skips_autograd(self, source):
        source.train()
        out = source.predict({"image": torch.rand(1, 3, 8, 8)})
        assert source.training and not out["normals"].requires_grad

    def test_missing_or_bad_image(self, source):
        with pytest.raises(FieldError, match="image"):
            source({"depth": torch.zeros(1, 1, 4, 4)})
        with pytest.raises(ShapeError, match="image"):
            source({"image": torch.zeros(1, 4, 8, 8)})


# ----------------------------------------------------------------------------- from depth
class TestFromDepth:
    H, W = 48, 64

    @pytest.mark.parametrize("n_raw", [(0.0, 0.0, -1.0), (0.3, -0.4, -1.0), (-0.6, 0.2, -0.5)])
    def test_plane_is_exact_and_outward(self, n_raw):
        K = _intrinsics()
        n = torch.tensor(n_raw, dtype=torch.float64)
        n = n / torch.linalg.vector_norm(n)
        depth = _plane_depth(K, self.H, self.W, n, c=-0.8)  # n . X = -0.8 < 0: the camera sees the n side
        assert (depth > 0).all()
        normals, valid = normals_from_depth(depth, K[None])
        assert valid.shape == (1, 1, self.H, self.W) and valid.dtype == torch.bool
        interior = torch.zeros(self.H, self.W, dtype=torch.bool)
        interior[1:-1, 1:-1] = True
        assert torch.equal(valid[0, 0], interior)  # border pixels lack a neighbour
        err = (normals[0, :, 1:-1, 1:-1] - n[:, None, None]).abs().max()
        assert float(err) < 1e-12
        assert (normals[0][:, ~interior] == 0).all()

    def test_fronto_parallel_plane_faces_the_camera(self):
        depth = torch.full((1, 1, 5, 6), 0.7, dtype=torch.float32)
        out = FromDepthNormalSource()({"depth": depth, "K": _intrinsics().float()[None]})
        assert out["normals"].dtype == torch.float32
        torch.testing.assert_close(out["normals"][0, :, 2, 3], torch.tensor([0.0, 0.0, -1.0]))

    def test_sphere_within_a_degree(self):
        K = _intrinsics(fx=80.0, fy=80.0, cx=31.5, cy=23.5)
        centre = torch.tensor([0.03, -0.02, 0.6], dtype=torch.float64)
        depth, n_true = _sphere_depth(K, self.H, self.W, centre, radius=0.15)
        normals, valid = normals_from_depth(depth, K[None])
        P = depth * _rays(K, self.H, self.W).permute(2, 0, 1)[None]
        view = -F.normalize(P, dim=1)
        facing = (n_true * view).sum(1, keepdim=True) > math.cos(math.radians(60.0))  # not grazing
        check = valid & facing & (depth > 0)
        assert int(check.sum()) > 200
        cos = (normals * n_true).sum(1, keepdim=True)[check].clamp(-1, 1)
        assert float(torch.rad2deg(torch.acos(cos)).max()) < 1.0
        assert ((normals * P).sum(1, keepdim=True)[valid] <= 0).all()  # outward everywhere
        assert not valid[depth == 0].any()  # background and silhouette pixels are invalid
        cross = torch.tensor([[0.0, 1.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0]], dtype=torch.float64)
        silhouette = (depth > 0) & (F.conv2d((depth == 0).double(), cross[None, None], padding=1) > 0)
        assert silhouette.any() and not valid[silhouette].any()

    def test_holes_invalidate_their_neighbourhood(self):
        depth = torch.full((1, 1, 7, 7), 0.5, dtype=torch.float64)
        depth[0, 0, 3, 3] = 0.0
        _, valid = normals_from_depth(depth, _intrinsics()[None])
        for i, j in [(3, 3), (2, 3), (4, 3), (3, 2), (3, 4)]:
            assert not valid[0, 0, i, j]
        assert valid[0, 0, 2, 2] and valid[0, 0, 1, 3]

    def test_depth_jumps(self):
        depth = torch.full((1, 1, 6, 8), 0.5, dtype=torch.float64)
        depth[..., 4:] = 0.8
        K = _intrinsics()[None]
        _, valid_all = normals_from_depth(depth, K)
        _, valid = normals_from_depth(depth, K, max_relative_jump=0.05)
        assert valid_all[0, 0, 1:-1, 3:5].all()
        assert not valid[0, 0, :, 3:5].any() and valid[0, 0, 1:-1, 1:3].all() and valid[0, 0, 1:-1, 5:7].all()

    def test_batch_with_per_image_intrinsics(self):
        K1, K2 = _intrinsics(), _intrinsics(fx=40.0, fy=45.0, cx=10.0, cy=30.0)
        n = F.normalize(torch.tensor([0.2, 0.3, -1.0], dtype=torch.float64), dim=0)
        depth = torch.cat([_plane_depth(K1, 20, 24, n, -0.5), _plane_depth(K2, 20, 24, n, -0.5)])
        src = FromDepthNormalSource(depth_key="sensor_depth")
        assert src.consumes == ("sensor_depth", "K")
        out = src({"sensor_depth": depth, "K": torch.stack([K1, K2])})
        torch.testing.assert_close(out["normals"][:, :, 1:-1, 1:-1], n.view(1, 3, 1, 1).expand(2, 3, 18, 22))

    def test_bad_input_raises(self):
        K = _intrinsics()[None]
        depth = torch.full((1, 1, 4, 4), 0.5, dtype=torch.float64)
        with pytest.raises(FieldError, match="negative"):
            normals_from_depth(-depth, K)
        with pytest.raises(NonFiniteError, match="depth"):
            normals_from_depth(depth * float("nan"), K)
        bad_K = K.clone()
        bad_K[0, 2, 2] = 2.0
        with pytest.raises(FieldError, match="last row"):
            normals_from_depth(depth, bad_K)
        with pytest.raises(ShapeError, match="K"):
            normals_from_depth(depth, K.expand(2, 3, 3))
        with pytest.raises(ShapeError, match="depth"):
            normals_from_depth(depth[:, 0], K)
        with pytest.raises(FieldError, match="depth_key"):
            FromDepthNormalSource(depth_key="rgb")
        with pytest.raises(FieldError, match="'depth'"):
            FromDepthNormalSource()({"K": K})


# ----------------------------------------------------------------------------- oracle / none
class TestOracleAndNone:
    def test_oracle_passes_ground_truth_through(self):
        gt = F.normalize(torch.randn(2, 3, 4, 5), dim=1)
        assert OracleNormalSource()({"normals": gt})["normals"] is gt
        gt[0, :, 0, 0] = 0.0  # no normal there ...
        valid = torch.ones(2, 4, 5, dtype=torch.bool)
        valid[0, 0, 0] = False  # ... and marked invalid: accepted, mask returned as (B, 1, H, W)
        out = OracleNormalSource()({"normals": gt, "normal_valid": valid})
        assert torch.equal(out["valid"], valid[:, None])
        with pytest.raises(FieldError, match="unit"):
            OracleNormalSource()({"normals": gt})

    def test_none_produces_nothing(self):
        src = NoNormalSource()
        assert src({"image": torch.zeros(1, 3, 4, 4)}) == {}
        assert src.produces == () and src.out_channels == 0 and not src.trainable

    def test_interface_attributes(self):
        table = {
            LearnedNormalSource: (("image",), ("normals",), 3, True),
            FromDepthNormalSource: (("depth", "K"), ("normals",), 3, False),
            OracleNormalSource: (("normals",), ("normals",), 3, False),
            NoNormalSource: ((), (), 0, False),
        }
        for cls, (consumes, produces, channels, trainable) in table.items():
            assert issubclass(cls, NormalSource)
            assert (cls.consumes, cls.produces, cls.out_channels, cls.trainable) == (
                consumes,
                produces,
                channels,
                trainable,
            )
        assert hasattr(LearnedNormalSource, "loss")


def test_registered_through_the_hook():
    # graspkit registers its built-in plugin modules itself, through the same hook
    reg = Registry(autoload=False)
    assert reg.pm.get_plugin("graspkit.builtin.normals") is normals_plugin
    assert reg.get("normal_source", reg.names("normal_source")[0]).distribution == "graspkit"
    assert reg.names("normal_source") == ["from_depth", "learned", "none", "oracle"]
    src = reg.create("normal_source", "from_depth", depth_key="sensor_depth", max_relative_jump=0.05)
    assert isinstance(src, FromDepthNormalSource) and src.consumes == ("sensor_depth", "K")
    assert isinstance(reg.create("normal_source", "none"), NoNormalSource)
    assert reg.get("normal_source", "oracle").description.startswith("Ground-truth normals")


def test_pixel_weighted_nll_is_the_weighted_mean_of_the_per_pixel_terms():
    from graspkit.components.normals import normal_nll_loss

    torch.manual_seed(0)
    pred = torch.nn.functional.normalize(torch.randn(2, 3, 4, 5, dtype=torch.float64), dim=1)
    gt = torch.nn.functional.normalize(torch.randn(2, 3, 4, 5, dtype=torch.float64), dim=1)
    kappa = torch.rand(2, 1, 4, 5, dtype=torch.float64) + 0.5
    per_pixel = normal_nll_loss(pred, kappa, gt, reduction="none")
    w = torch.rand(2, 4, 5, dtype=torch.float64) * 3
    used = (pred * gt).sum(1).abs() < 0.999
    expected = (w * per_pixel).sum() / (w * used).sum()
    got = normal_nll_loss(pred, kappa, gt, pixel_weight=w)
    torch.testing.assert_close(got, expected)
    # all-ones weights reproduce Bae et al.'s plain mean; the (B, 1, H, W) layout is accepted
    torch.testing.assert_close(
        normal_nll_loss(pred, kappa, gt, pixel_weight=torch.ones(2, 1, 4, 5, dtype=torch.float64)),
        normal_nll_loss(pred, kappa, gt),
    )
    with pytest.raises(FieldError, match="pixel_weight: must be >= 0"):
        normal_nll_loss(pred, kappa, gt, pixel_weight=-w)
    with pytest.raises(ShapeError, match="pixel_weight: expected shape"):
        normal_nll_loss(pred, kappa, gt, pixel_weight=w[:, :3])


def test_object_weight_weights_instance_pixels():
    from graspkit.components.normals import LearnedNormalSource, normal_nll_loss

    torch.manual_seed(1)
    src = LearnedNormalSource("mobilenetv3_small_100", object_weight=4.0)
    image = torch.rand(1, 3, 32, 48)
    gt = torch.nn.functional.normalize(torch.randn(1, 3, 32, 48), dim=1)
    instance = torch.zeros(1, 32, 48, dtype=torch.long)
    instance[:, 8:20, 10:30] = 2
    out = src({"image": image})
    got = src.loss(out, {"image": image, "normals": gt, "instance": instance})
    per_pixel = normal_nll_loss(out["normals"], out["kappa"], gt, reduction="none")
    used = (out["normals"] * gt).sum(1).abs() < 0.999  # Bae et al.'s skipped pixels do not count
    w = torch.where(instance > 0, 4.0, 1.0) * used
    torch.testing.assert_close(got, (w * per_pixel).sum() / w.sum())
    with pytest.raises(FieldError, match="no 'instance'"):
        src.loss(out, {"image": image, "normals": gt})
    with pytest.raises(FieldError, match="object_weight"):
        LearnedNormalSource("mobilenetv3_small_100", object_weight=-1.0)


# ----------------------------------------------------------------------------- closing_direction option
_WITH_NORMALS = {
    "learned": {"backbone": "test_resnet"},
    "from_depth": {},
    "oracle": {},
}


@pytest.mark.parametrize("name", sorted(_WITH_NORMALS))
@pytest.mark.parametrize("closing_direction", [True, False])
def test_closing_direction_decides_who_provides_n_x(name, closing_direction):
    """``True`` (the default, the paper's): the source provides ``n_x``; ``False``: nothing, the head
    regresses it. The class default stays the paper's, whatever an instance was built with."""
    import graspkit
    from graspkit.pipeline.pipeline import provided_by_role

    reg = graspkit.get_registry()
    rep = graspkit.get_representation("monograsp")
    detector = reg.create("detector", "oracle")
    src = reg.create("normal_source", name, closing_direction=closing_direction, **_WITH_NORMALS[name])
    want = {"keypoint": "p", "closing_direction": "n_x"} if closing_direction else {"keypoint": "p"}
    assert provided_by_role(rep, detector, src) == want
    assert src.closing_direction is closing_direction and src.produces == ("normals",)
    assert src.provides == (("closing_direction",) if closing_direction else ())
    assert type(src).provides == ("closing_direction",)
    default = reg.create("normal_source", name, **_WITH_NORMALS[name])
    assert default.closing_direction is True and provided_by_role(rep, detector, default) == {
        "keypoint": "p", "closing_direction": "n_x"}  # fmt: skip
    # it changes no weight: train.init may carry a normal network across it
    assert "closing_direction" in type(src).inference_options
    assert default.state_dict().keys() == src.state_dict().keys()


def test_the_none_source_takes_only_closing_direction_false():
    import graspkit
    from graspkit.config.store import component_node
    from graspkit.core.errors import ConfigError
    from graspkit.pipeline.pipeline import provided_by_role

    rep = graspkit.get_representation("monograsp")
    detector = graspkit.get_registry().create("detector", "oracle")
    for src in (NoNormalSource(), NoNormalSource(closing_direction=False)):
        assert src.provides == () and provided_by_role(rep, detector, src) == {"keypoint": "p"}
    with pytest.raises(ConfigError, match="closing_direction must be false"):
        NoNormalSource(closing_direction=True)
    # every source's Hydra node lists the option with its default
    nodes = {n: component_node("normal_source", n)["options"] for n in ("learned", "from_depth", "oracle", "none")}
    assert {n: o["closing_direction"] for n, o in nodes.items()} == {
        "learned": True, "from_depth": True, "oracle": True, "none": False}  # fmt: skip


@settings(max_examples=40, deadline=None)
@given(
    st.one_of(st.none(), st.integers(), st.floats(allow_nan=False), st.text(max_size=6),
              st.sampled_from(["true", "false", "True"]), st.lists(st.booleans(), max_size=2))
)  # fmt: skip
def test_a_non_bool_closing_direction_is_a_clear_config_error(value):
    from graspkit.core.errors import ConfigError

    for cls in (OracleNormalSource, FromDepthNormalSource):
        with pytest.raises(ConfigError, match=r"closing_direction must be true or false, got"):
            cls(closing_direction=value)

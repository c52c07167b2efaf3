"""CornerNet focal loss: slow reference from the formula, hand-worked example, clamp, mask, gradient."""

from __future__ import annotations

import math

import pytest
import torch

from graspkit.components.losses import focal_loss
from graspkit.core.errors import ConfigError, FieldError, NonFiniteError, ShapeError


def focal_loss_naive(logits, target, alpha=2.0, beta=4.0, eps=1e-4, mask=None) -> float:
    """Straight from CornerNet eq. 1 with p = clamp(sigmoid(x), eps, 1 - eps), one cell at a time."""
    x, y = logits.double().reshape(-1).tolist(), target.double().reshape(-1).tolist()
    m = [1.0] * len(x) if mask is None else torch.broadcast_to(mask, logits.shape).double().reshape(-1).tolist()
    total, n_pos = 0.0, 0.0
    for xi, yi, mi in zip(x, y, m, strict=True):
        p = min(max(1.0 / (1.0 + math.exp(-xi)), eps), 1.0 - eps)
        if yi == 1.0:
            total += mi * (1 - p) ** alpha * math.log(p)
            n_pos += mi
        else:
            total += mi * (1 - yi) ** beta * p**alpha * math.log(1 - p)
    return -total / n_pos if n_pos > 0 else -total


def random_case(seed: int, shape=(2, 1, 5, 7), dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    logits = (torch.randn(shape, generator=g) * 3).to(dtype)
    target = torch.rand(shape, generator=g).to(dtype) ** 3
    flat = target.reshape(-1)
    flat[torch.randperm(flat.numel(), generator=g)[:3]] = 1.0
    return logits, target


def test_hand_worked_example():
    # cells: x = 0 (p = 1/2, y = 1), x = ln 3 (p = 3/4, y = 1/2), x = -ln 3 (p = 1/4, y = 0); N_pos = 1
    logits = torch.tensor([0.0, math.log(3.0), -math.log(3.0)], dtype=torch.float64).reshape(1, 1, 1, 3)
    target = torch.tensor([1.0, 0.5, 0.0], dtype=torch.float64).reshape(1, 1, 1, 3)
    # L = (1/2)^2 ln 2 + (1/2)^4 (3/4)^2 ln 4 + (1/4)^2 ln(4/3)
    expected = 0.25 * math.log(2) + 0.0625 * 0.5625 * math.log(4) + 0.0625 * math.log(4 / 3)
    assert float(focal_loss(logits, target)) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(0.2400038, abs=1e-7)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_matches_naive_reference(seed, dtype):
    logits, target = random_case(seed, dtype=dtype)
    loss = focal_loss(logits, target)
    assert loss.dtype == dtype and loss.shape == ()
    rel = 1e-5 if dtype == torch.float32 else 1e-12
    assert float(loss) == pytest.approx(focal_loss_naive(logits, target), rel=rel)


@pytest.mark.parametrize("alpha,beta", [(1.0, 2.0), (0.0, 0.0), (3.0, 1.5)])
def test_other_exponents(alpha, beta):
    logits, target = random_case(11)
    got = float(focal_loss(logits, target, alpha=alpha, beta=beta))
    assert got == pytest.approx(focal_loss_naive(logits, target, alpha, beta), rel=1e-12)


def test_no_positive_cell_is_unnormalised_negative_sum():
    logits, target = random_case(3)
    target = target.clamp(max=0.9)
    got = float(focal_loss(logits, target))
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    expected = -float(((1 - target) ** 4 * p**2 * torch.log(1 - p)).sum())
    assert got == pytest.approx(expected, rel=1e-12)
    assert got == pytest.approx(focal_loss_naive(logits, target), rel=1e-12)


def test_normalised_by_positive_count_over_batch():
    logits, target = random_case(4)
    n_pos = int((target == 1).sum())
    assert n_pos == 3
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    terms = torch.where(target == 1, (1 - p) ** 2 * torch.log(p), (1 - target) ** 4 * p**2 * torch.log(1 - p))
    assert float(focal_loss(logits, target)) == pytest.approx(-float(terms.sum()) / n_pos, rel=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_clamp_semantics_at_extreme_logits(dtype):
    # y = 0 with x = +40: p clamps to 1 - eps, log(1 - p) = log(eps); y = 1 with x = -40: log p = log(eps)
    logits = torch.tensor([40.0, -40.0], dtype=dtype).reshape(1, 1, 1, 2)
    target = torch.tensor([0.0, 1.0], dtype=dtype).reshape(1, 1, 1, 2)
    eps = 1e-4
    expected = -((1 - eps) ** 2 * math.log(eps) + (1 - eps) ** 2 * math.log(eps))
    got = focal_loss(logits, target)
    assert torch.isfinite(got)
    assert float(got) == pytest.approx(expected, rel=1e-5 if dtype == torch.float32 else 1e-12)
    # where the clamp is active the gradient is zero, as with clamp(sigmoid(x))
    x = logits.clone().requires_grad_(True)
    focal_loss(x, target).backward()
    assert torch.equal(x.grad, torch.zeros_like(x))


def test_log_one_minus_p_keeps_precision_in_float32():
    # x = 8: 1 - sigmoid(x) = 3.35e-4 loses ~3 digits when rounded in float32; logsigmoid(-x) does not.
    logits = torch.tensor([8.0, 0.0]).reshape(1, 1, 1, 2)
    target = torch.tensor([0.0, 1.0]).reshape(1, 1, 1, 2)
    got = float(focal_loss(logits, target))
    assert got == pytest.approx(focal_loss_naive(logits, target), rel=1e-6)


def test_mask_ignores_cells_in_both_terms_and_in_n_pos():
    logits, target = random_case(5)
    mask = torch.rand(target.shape, generator=torch.Generator().manual_seed(1)) > 0.3
    got = float(focal_loss(logits, target, mask=mask))
    assert got == pytest.approx(focal_loss_naive(logits, target, mask=mask), rel=1e-12)
    ones = torch.ones(1, 1, 1, 1, dtype=torch.bool)  # broadcast
    assert float(focal_loss(logits, target, mask=ones)) == pytest.approx(float(focal_loss(logits, target)), rel=1e-12)
    # changing a masked-out cell changes nothing
    logits2 = logits.clone()
    logits2[~mask] += 5.0
    assert float(focal_loss(logits2, target, mask=mask)) == pytest.approx(got, rel=1e-12)


def test_gradcheck_float64():
    logits, target = random_case(7, shape=(2, 1, 3, 4))
    logits = logits.clamp(-4, 4).requires_grad_(True)  # keep away from the clamp kinks
    assert torch.autograd.gradcheck(lambda x: focal_loss(x, target), (logits,))


def test_gradient_matches_autograd_of_reference_formula():
    logits, target = random_case(8)
    x1 = logits.clone().requires_grad_(True)
    focal_loss(x1, target).backward()
    x2 = logits.clone().requires_grad_(True)
    p = torch.sigmoid(x2).clamp(1e-4, 1 - 1e-4)
    terms = torch.where(target == 1, (1 - p) ** 2 * torch.log(p), (1 - target) ** 4 * p**2 * torch.log(1 - p))
    (-terms.sum() / (target == 1).sum()).backward()
    torch.testing.assert_close(x1.grad, x2.grad, rtol=1e-10, atol=1e-12)


def test_bad_input_raises_typed_errors():
    logits, target = random_case(9)
    with pytest.raises(ShapeError, match="target"):
        focal_loss(logits, target[:, :, :-1])
    with pytest.raises(ShapeError, match="logits"):
        focal_loss(logits[0], target[0])
    with pytest.raises(FieldError, match=r"target.*\[0, 1\]"):
        focal_loss(logits, target * 2)
    with pytest.raises(NonFiniteError, match="logits"):
        focal_loss(torch.full_like(logits, math.nan), target)
    with pytest.raises(ConfigError, match="eps"):
        focal_loss(logits, target, eps=0.0)
    with pytest.raises(ShapeError, match="mask"):
        focal_loss(logits, target, mask=torch.ones(3, dtype=torch.bool))
    with pytest.raises(FieldError, match="mask"):
        focal_loss(logits, target, mask=torch.full(target.shape, 2.0, dtype=torch.float64))

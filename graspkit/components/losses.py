"""Training losses of graspkit's learned components (torch).

:func:`focal_loss` is the CornerNet penalty-reduced pixel-wise focal loss that CenterNet and
GKNet (the MonoGraspNet Keypoint-Network) train their keypoint heatmaps with.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from graspkit.core.checks import check_finite
from graspkit.core.errors import ConfigError, FieldError, ShapeError

__all__ = ["focal_loss"]


def focal_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    *,
    alpha: float = 2.0,
    beta: float = 4.0,
    eps: float = 1e-4,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """CornerNet focal loss on heatmap logits (Law & Deng 2018, eq. 1; CenterNet, GKNet).

    With ``p = clamp(sigmoid(x), eps, 1 - eps)`` per cell::

        L = -(1 / N_pos) * sum_cells { (1 - p)^alpha * log(p)                    if y == 1
                                     { (1 - y)^beta * p^alpha * log(1 - p)       otherwise

    where ``N_pos`` is the number of cells whose target is *exactly* 1 (the Gaussian peaks),
    counted over the whole batch, as in the CornerNet/CenterNet reference ``_neg_loss``.
    When ``N_pos == 0`` (images without keypoints) the loss is the plain, un-normalised sum of
    the negative term, ``-sum (1-y)^beta p^alpha log(1-p)``, again as in the reference.

    Numerics: ``log p`` and ``log(1 - p)`` are computed as ``logsigmoid(x)`` and
    ``logsigmoid(-x)`` and then clamped to ``[log eps, log(1 - eps)]``. Because ``log`` is
    monotone this equals ``log(clamp(sigmoid(x), eps, 1 - eps))`` exactly (and
    ``1 - clamp(q, eps, 1 - eps) = clamp(1 - q, eps, 1 - eps)``), so the clamp semantics,
    including the zero gradient where the clamp is active, are those of the reference, but
    ``log(1 - p)`` keeps full precision for large logits instead of rounding ``1 - sigmoid(x)``.
    ``p`` and ``1 - p`` themselves are ``exp`` of those clamped logs.

    Args:
        logits: ``(B, C, h, w)`` raw heatmap scores ``x`` (before the sigmoid); float32 or float64.
        target: ``(B, C, h, w)`` Gaussian targets ``y`` in ``[0, 1]``; peaks exactly 1.
        alpha: focusing exponent on ``(1 - p)`` / ``p`` (2 in CornerNet).
        beta: exponent of the penalty reduction ``(1 - y)`` around peaks (4 in CornerNet).
        eps: probability clamp, ``0 < eps < 0.5`` (1e-4 in CornerNet).
        mask: optional cell weights broadcastable to ``logits`` (bool, or floats in ``[0, 1]``);
            cells with weight 0 are ignored in both terms *and* in ``N_pos`` (e.g. padding).
            A positive cell counts ``weight`` towards ``N_pos``.

    Returns:
        Scalar tensor (dtype of ``logits``), mean over positive cells as above.

    Raises:
        ShapeError: ``logits`` not 4-D, ``target`` of another shape, or ``mask`` not broadcastable.
        FieldError: ``target`` outside ``[0, 1]`` or a ``mask`` weight outside ``[0, 1]``.
        NonFiniteError: NaN/inf in ``logits`` or ``target``.
        ConfigError: ``eps`` not in ``(0, 0.5)``, or negative ``alpha``/``beta``.

    Example:
        >>> x = torch.zeros(1, 1, 1, 2)          # p = 0.5 in both cells
        >>> y = torch.tensor([[[[1.0, 0.0]]]])   # one positive, one negative
        >>> float(focal_loss(x, y))              # -(0.25 log .5 + 0.25 log .5) / 1
        0.3465735912322998
    """
    if logits.ndim != 4:
        raise ShapeError(f"logits: expected shape (B, C, h, w), got {tuple(logits.shape)}")
    if tuple(target.shape) != tuple(logits.shape):
        raise ShapeError(f"target: expected the shape of logits {tuple(logits.shape)}, got {tuple(target.shape)}")
    if not (0.0 < eps < 0.5):
        raise ConfigError(f"eps: expected 0 < eps < 0.5, got {eps}")
    if alpha < 0 or beta < 0:
        raise ConfigError(f"alpha, beta: expected non-negative exponents, got alpha={alpha}, beta={beta}")
    check_finite(logits.detach(), "logits")
    check_finite(target, "target")
    target = target.to(logits.dtype)
    lo, hi = torch.aminmax(target.detach())
    if float(lo) < 0.0 or float(hi) > 1.0:
        raise FieldError(f"target: heatmap values must lie in [0, 1], got range [{float(lo):g}, {float(hi):g}]")

    log_lo, log_hi = math.log(eps), math.log1p(-eps)
    log_p = F.logsigmoid(logits).clamp(log_lo, log_hi)
    log_1mp = F.logsigmoid(-logits).clamp(log_lo, log_hi)
    pos = target == 1
    pos_term = torch.exp(log_1mp) ** alpha * log_p
    neg_term = (1 - target) ** beta * torch.exp(log_p) ** alpha * log_1mp
    per_cell = torch.where(pos, pos_term, neg_term)

    if mask is None:
        num_pos = pos.sum().to(logits.dtype)
        total = per_cell.sum()
    else:
        try:
            weight = torch.broadcast_to(mask, logits.shape).to(logits.dtype)
        except RuntimeError as exc:
            raise ShapeError(
                f"mask: expected a shape broadcastable to {tuple(logits.shape)}, got {tuple(mask.shape)}"
            ) from exc
        wlo, whi = torch.aminmax(weight.detach())
        if float(wlo) < 0.0 or float(whi) > 1.0:
            raise FieldError(f"mask: weights must lie in [0, 1], got range [{float(wlo):g}, {float(whi):g}]")
        num_pos = (pos * weight).sum()
        total = (per_cell * weight).sum()
    # Reference behaviour: divide by N_pos only if there is a positive cell.
    return -torch.where(num_pos > 0, total / num_pos.clamp_min(torch.finfo(logits.dtype).tiny), total)

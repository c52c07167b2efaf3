"""Normal sources: dense, per-pixel, camera-frame surface normals (the dense kind of GeometryHead).

graspkit's normal convention (every source, every loss, every test):
    * camera frame, OpenCV axes (+x right, +y down, +z forward);
    * **outward**: the normal of a visible surface points to the camera's side, ``n . P <= 0``
      for the surface point ``P`` (camera frame); a surface facing the camera head-on has
      ``n = (0, 0, -1)``;
    * unit length; maps are ``(B, 3, H, W)``, channel ``c`` = axis ``c``; pixel ``(u, v)`` =
      (column, row) as in :mod:`graspkit.core.camera`.

Bae et al. (2021) store their ground truth in a different camera convention (roughly ``-n`` in
these axes). graspkit trains :class:`LearnedNormalSource` from scratch on graspkit-convention
ground truth, so no conversion happens anywhere; anyone loading one of Bae's checkpoints must
convert its output at that boundary.

Interface shared by the sources (all ``torch.nn.Module``):
    ``forward(batch) -> dict``: ``"normals"`` ``(B, 3, H, W)`` and, where the source has them,
    ``"kappa"`` ``(B, 1, H, W)`` (concentration, > 0) and ``"valid"`` ``(B, 1, H, W)`` bool.
    ``predict(batch)``: the same in eval mode without autograd.
    Class attributes ``consumes`` (batch keys read), ``produces`` (``("normals",)``, or ``()``
    for :class:`NoNormalSource`), ``out_channels`` (channels the source adds to a keypoint
    crop: 3 or 0) and ``trainable``; trainable sources also have ``loss(outputs, batch)``.
    ``provides``: the field roles the source covers, ``("closing_direction",)`` (MonoGraspNet's
    ``n_x = -normal(p)``) or ``()``, set per instance by the option ``closing_direction``.

The option ``closing_direction`` (every source that produces normals; default ``True``, the
paper's pipeline): ``True`` = the source provides the closing direction, the pipeline sets
``n_x = -normal(p)`` at each keypoint and the head does not regress it; ``False`` = the source
provides no field (``provides == ()``): its normals are only input channels of the head, and the
head regresses ``n_x`` itself, as it does with ``normal_source=none``. It changes no weight of a
source (an ``inference_options`` entry, so ``train.init.normal_source`` carries a normal network
across it), but it changes the head's fields: a head built for one setting does not fit the other.

Batch keys: ``"image"`` ``(B, 3, H, W)`` float; ``"depth"`` / ``"sensor_depth"`` ``(B, 1, H, W)``
camera z in metres, 0 = no measurement; ``"normals"`` ``(B, 3, H, W)`` ground truth;
``"normal_valid"`` ``(B, 1, H, W)`` or ``(B, H, W)`` bool; ``"K"`` ``(B, 3, 3)`` intrinsics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from graspkit.components.backbones import build_backbone
from graspkit.components.layers import conv_bn_act, eval_mode
from graspkit.core.arrays import Array, as_float_array, namespace
from graspkit.core.checks import check_finite, check_shape
from graspkit.core.errors import ConfigError, FieldError, ShapeError, format_indices

KAPPA_MIN = 0.01
"""Lower bound of the concentration: ``kappa = ELU(x) + 1 + KAPPA_MIN`` (Bae et al. 2021)."""

COS_SKIP = 0.999
"""Pixels with ``|n_hat . n| >= COS_SKIP`` are skipped by :func:`normal_nll_loss` (Bae et al.)."""

UNIT_TOL = 1e-3
"""Tolerance on ``| |n| - 1 |`` for normal maps handed to graspkit (admits float32 rounding)."""

Batch = Mapping[str, Any]


# ----------------------------------------------------------------------------------- helpers
def _get(batch: Batch, key: str, who: str) -> Tensor:
    if not isinstance(batch, Mapping):
        raise FieldError(f"{who}: batch must be a mapping of name -> tensor, got {type(batch).__name__}")
    if key not in batch:
        raise FieldError(f"{who}: batch has no {key!r} (keys: {sorted(batch)})")
    value = batch[key]
    if not isinstance(value, Tensor):
        raise FieldError(f"{who}: batch[{key!r}] must be a torch.Tensor, got {type(value).__name__}")
    return value


def _check_map(x: Tensor, channels: int, name: str) -> None:
    check_shape(x, (channels, None, None), name, batch_ndim=1)


def _as_mask(mask: Tensor | None, like: Tensor, name: str) -> Tensor:
    """``(B, 1, H, W)`` bool mask matching ``like`` ``(B, C, H, W)``; ``None`` -> all true."""
    B, _, H, W = like.shape
    if mask is None:
        return torch.ones((B, 1, H, W), dtype=torch.bool, device=like.device)
    if mask.dtype != torch.bool:
        raise FieldError(f"{name}: must be a bool tensor, got {mask.dtype}")
    if mask.ndim == 3:
        mask = mask[:, None]
    if tuple(mask.shape) != (B, 1, H, W):
        raise ShapeError(f"{name}: expected shape ({B}, 1, {H}, {W}) or ({B}, {H}, {W}), got {tuple(mask.shape)}")
    return mask


def _check_unit_map(n: Tensor, valid: Tensor, name: str, tol: float = UNIT_TOL) -> None:
    """Require ``|n| = 1`` (within ``tol``) wherever ``valid``; names the offending batch items."""
    bad = ((torch.linalg.vector_norm(n, dim=1, keepdim=True) - 1.0).abs() > tol) & valid
    if bool(bad.any()):
        rows = bad.flatten(1).any(dim=1).cpu().numpy()
        raise FieldError(
            f"{name}: not unit normals (| |n| - 1 | > {tol}) at valid pixels of batch items {format_indices(rows)}"
        )


def _check_same_size(a: Tensor, a_name: str, b: Tensor, b_name: str) -> None:
    if a.shape[0] != b.shape[0] or a.shape[-2:] != b.shape[-2:]:
        raise ShapeError(f"{b_name}: shape {tuple(b.shape)} does not match {a_name} {tuple(a.shape)} in B, H, W")


# ----------------------------------------------------------------------------------- losses
def normal_nll_loss(
    pred_normals: Tensor,
    kappa: Tensor,
    gt_normals: Tensor,
    valid_mask: Tensor | None = None,
    *,
    cos_skip: float = COS_SKIP,
    reduction: Literal["mean", "sum", "none"] = "mean",
    pixel_weight: Tensor | None = None,
) -> Tensor:
    """Bae et al.'s angular-vMF negative log-likelihood ("AngMF") of ground-truth normals.

    Per used pixel, with ``theta = acos(n_hat . n)``::

        nll = -log(kappa^2 + 1) + kappa * theta + log(1 + exp(-kappa * pi))

    (the NLL of ``p(n) ∝ (kappa^2 + 1) / (1 + exp(-kappa pi)) * exp(-kappa theta)`` up to the
    constant ``log 2 pi``). A pixel is *used* when ``valid_mask`` is true there and
    ``|n_hat . n| < cos_skip``. **Skipped** pixels (``|cos| >= cos_skip``, i.e. prediction within
    ~2.6° of the ground truth or of its antipode, where ``d acos / d cos = -1 / sqrt(1 - cos^2)``
    blows up) are left out entirely, as Bae et al. do: they add nothing to the sum, do not count
    in the mean's denominator, and receive exactly zero gradient (for ``n_hat`` and for
    ``kappa``) — never NaN, because ``acos`` is only evaluated at a safe value there. The skip
    decision is made on detached values.

    Args:
        pred_normals: ``(B, 3, H, W)`` predicted unit normals (graspkit convention).
        kappa: ``(B, 1, H, W)`` predicted concentrations, ``> 0``.
        gt_normals: ``(B, 3, H, W)`` ground-truth unit normals (unit where valid).
        valid_mask: ``(B, 1, H, W)`` or ``(B, H, W)`` bool, or ``None`` (every pixel valid).
        cos_skip: skip threshold on ``|cos|``.
        reduction: ``"mean"`` over used pixels of the whole batch (Bae et al.; a batch without
            any used pixel gives 0, still attached to the graph, never NaN), ``"sum"``, or
            ``"none"`` — the ``(B, H, W)`` per-pixel map with zeros at unused pixels.
        pixel_weight: optional ``(B, 1, H, W)`` or ``(B, H, W)`` finite weights ``>= 0`` (default:
            1 everywhere, Bae et al.). ``"mean"`` becomes the weighted mean
            ``sum(w nll) / sum(w)`` over used pixels, ``"sum"`` and ``"none"`` weight each pixel.
    Returns:
        scalar tensor (``"mean"``, ``"sum"``) or ``(B, H, W)``.
    Raises:
        ShapeError, NonFiniteError, FieldError: bad shapes, non-finite values, ``kappa <= 0``
        or non-unit normals at valid pixels.

    Example:
        >>> n = torch.tensor([1.0, 0.0, 0.0]).view(1, 3, 1, 1)
        >>> gt = torch.tensor([0.0, 1.0, 0.0]).view(1, 3, 1, 1)
        >>> round(float(normal_nll_loss(n, torch.ones(1, 1, 1, 1), gt)), 4)  # -log 2 + pi/2 + log(1 + e^-pi)
        0.92
    """
    _check_map(pred_normals, 3, "pred_normals")
    _check_map(kappa, 1, "kappa")
    _check_map(gt_normals, 3, "gt_normals")
    _check_same_size(pred_normals, "pred_normals", kappa, "kappa")
    _check_same_size(pred_normals, "pred_normals", gt_normals, "gt_normals")
    if reduction not in ("mean", "sum", "none"):
        raise FieldError(f"reduction: expected 'mean', 'sum' or 'none', got {reduction!r}")
    if not 0.0 < cos_skip <= 1.0:
        raise FieldError(f"cos_skip: must lie in (0, 1], got {cos_skip}")
    valid = _as_mask(valid_mask, pred_normals, "valid_mask")
    check_finite(pred_normals, "pred_normals")
    check_finite(kappa, "kappa")
    if bool((kappa <= 0).any()):
        raise FieldError("kappa: must be > 0 everywhere")
    _check_unit_map(pred_normals, torch.ones_like(valid), "pred_normals")
    _check_unit_map(gt_normals, valid, "gt_normals")
    gt = torch.where(valid, gt_normals, torch.zeros_like(gt_normals)).to(pred_normals.dtype)

    cos = (pred_normals * gt).sum(dim=1)  # (B, H, W)
    used = valid[:, 0] & (cos.detach().abs() < cos_skip)
    # Double-where: acos only ever sees a safe value, so skipped pixels get a zero (not NaN) gradient.
    theta = torch.acos(torch.where(used, cos, torch.zeros_like(cos)))
    k = kappa[:, 0]
    nll = -torch.log1p(k * k) + k * theta + F.softplus(-math.pi * k)
    nll = torch.where(used, nll, torch.zeros_like(nll))
    if pixel_weight is None:
        weight = used.to(nll.dtype)
    else:
        weight = _pixel_weight(pixel_weight, pred_normals) * used.to(nll.dtype)
        nll = nll * weight
    if reduction == "none":
        return nll
    if reduction == "sum":
        return nll.sum()
    total = weight.sum()
    return nll.sum() / torch.where(total > 0, total, torch.ones_like(total))


def _pixel_weight(weight: Tensor, like: Tensor) -> Tensor:
    """``(B, H, W)`` float weights from a ``(B, 1, H, W)`` or ``(B, H, W)`` map; finite, ``>= 0``."""
    if weight.ndim == 4 and weight.shape[1] == 1:
        weight = weight[:, 0]
    B, _, H, W = like.shape
    if tuple(weight.shape) != (B, H, W):
        raise ShapeError(
            f"pixel_weight: expected shape ({B}, 1, {H}, {W}) or ({B}, {H}, {W}), got {tuple(weight.shape)}"
        )
    check_finite(weight, "pixel_weight")
    if bool((weight < 0).any()):
        raise FieldError("pixel_weight: must be >= 0 everywhere")
    return weight.to(like.dtype)


def expected_angular_error(kappa: Array) -> Array:
    """Expected angle (radians) between the true normal and the predicted mean under the
    angular vMF of concentration ``kappa``::

        alpha = 2 kappa / (kappa^2 + 1) + pi e^{-kappa pi} / (1 + e^{-kappa pi})

    ``alpha -> pi / 2`` as ``kappa -> 0`` (uniform over the sphere) and ``~ 2 / kappa`` for large
    ``kappa``; strictly decreasing in ``kappa``. Numpy or torch, any shape, differentiable.

    Args:
        kappa: ``(...)`` concentrations ``>= 0`` (numpy, torch, or a Python number).
    Returns:
        ``(...)`` expected angular errors in radians, in ``(0, pi/2]`` (numpy for Python numbers).
    """
    kappa = as_float_array(kappa)
    xp = namespace(kappa)
    e = xp.exp(-math.pi * kappa)  # <= 1 for kappa >= 0: no overflow
    return 2.0 * kappa / (kappa * kappa + 1.0) + math.pi * e / (1.0 + e)


# ----------------------------------------------------------------------------------- geometry
def normals_from_depth(depth: Tensor, K: Tensor, *, max_relative_jump: float | None = None) -> tuple[Tensor, Tensor]:
    """Outward unit normals of a depth map by central differences of back-projected points.

    ``P(u, v) = depth(u, v) K^-1 [u, v, 1]^T`` (OpenCV; depth = camera z). With
    ``P_u = P(u+1, v) - P(u-1, v)`` and ``P_v = P(u, v+1) - P(u, v-1)`` the normal is
    ``normalize(P_v x P_u)``, which points to the camera for a surface the camera sees (a
    fronto-parallel plane gives ``(0, 0, -1)``); where neighbours straddle a discontinuity and the
    cross product ends up pointing away (``n . P > 0``) it is flipped, so ``n . P <= 0`` always.
    For a plane the result is exact (both differences lie in the plane).

    A pixel is valid when it and its four neighbours have ``depth > 0``, it is not on the image
    border (a neighbour is missing), the cross product is non-zero and — if
    ``max_relative_jump`` is given — every neighbour's depth is within
    ``max_relative_jump * depth`` of its own. Invalid pixels get the normal ``0``.

    Args:
        depth: ``(B, 1, H, W)`` camera z in metres, ``>= 0`` (0 = no measurement).
        K: ``(B, 3, 3)`` intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.
        max_relative_jump: optional depth-discontinuity threshold (e.g. 0.05).
    Returns:
        (normals ``(B, 3, H, W)``, valid ``(B, 1, H, W)`` bool), in ``depth``'s dtype/device.
    Raises:
        ShapeError, NonFiniteError, FieldError: bad shapes, non-finite or negative depth, a ``K``
        whose last row is not ``[0, 0, 1]``.
    """
    _check_map(depth, 1, "depth")
    check_shape(K, (3, 3), "K", batch_ndim=1)
    if K.shape[0] != depth.shape[0]:
        raise ShapeError(f"K: has {K.shape[0]} matrices, depth has {depth.shape[0]} images")
    if not depth.is_floating_point():
        raise FieldError(f"depth: must be a floating tensor, got {depth.dtype}")
    check_finite(depth, "depth")
    check_finite(K, "K")
    if bool((depth < 0).any()):
        rows = (depth < 0).flatten(1).any(dim=1).cpu().numpy()
        raise FieldError(f"depth: negative values in batch items {format_indices(rows)}")
    K = K.to(depth.dtype)
    last = torch.tensor([0.0, 0.0, 1.0], dtype=depth.dtype, device=depth.device)
    if not bool(torch.allclose(K[:, 2], last.expand_as(K[:, 2]))):
        raise FieldError("K: last row must be [0, 0, 1] (depth is camera z)")
    H, W = depth.shape[-2:]
    v, u = torch.meshgrid(
        torch.arange(H, dtype=depth.dtype, device=depth.device),
        torch.arange(W, dtype=depth.dtype, device=depth.device),
        indexing="ij",
    )
    pix = torch.stack([u, v, torch.ones_like(u)])  # (3, H, W)
    rays = torch.einsum("bij,jhw->bihw", torch.linalg.inv(K), pix)  # z component == 1
    P = rays * depth  # (B, 3, H, W)

    P_u = torch.zeros_like(P)
    P_v = torch.zeros_like(P)
    P_u[..., :, 1:-1] = P[..., :, 2:] - P[..., :, :-2]
    P_v[..., 1:-1, :] = P[..., 2:, :] - P[..., :-2, :]
    n = torch.linalg.cross(P_v, P_u, dim=1)
    flip = (n * P).sum(dim=1, keepdim=True) > 0
    n = torch.where(flip, -n, n)
    norm = torch.linalg.vector_norm(n, dim=1, keepdim=True)

    d = depth[:, 0]
    valid = torch.zeros_like(d, dtype=torch.bool)
    c = d[:, 1:-1, 1:-1]
    neighbours = (d[:, 1:-1, 2:], d[:, 1:-1, :-2], d[:, 2:, 1:-1], d[:, :-2, 1:-1])
    inner = c > 0
    for nb in neighbours:
        inner = inner & (nb > 0)
        if max_relative_jump is not None:
            inner = inner & ((nb - c).abs() <= max_relative_jump * c)
    valid[:, 1:-1, 1:-1] = inner
    valid = valid[:, None] & (norm > 0)
    safe_norm = torch.where(valid, norm, torch.ones_like(norm))
    normals = torch.where(valid, n / safe_norm, torch.zeros_like(n))
    return normals, valid


# ----------------------------------------------------------------------------------- sources
class NormalSource(nn.Module):
    """Base of the normal sources (see the module docstring for the interface and the option
    ``closing_direction``, which a subclass applies with :meth:`_set_closing_direction`)."""

    consumes: ClassVar[tuple[str, ...]] = ()
    produces: ClassVar[tuple[str, ...]] = ("normals",)
    provides: ClassVar[tuple[str, ...]] = ("closing_direction",)
    """Class default (the paper's); an instance built with ``closing_direction=False`` has ``()``."""
    out_channels: ClassVar[int] = 3
    trainable: ClassVar[bool] = False
    inference_options: ClassVar[tuple[str, ...]] = ("closing_direction",)
    """Factory options that change no weight (``train.init.normal_source`` may change them)."""
    closing_direction: bool = True

    def _set_closing_direction(self, closing_direction: bool) -> None:
        """Apply the ``closing_direction`` option: whether this source provides the field with role
        ``closing_direction`` (``n_x = -normal(p)``) or only head input channels."""
        if not isinstance(closing_direction, bool):
            raise ConfigError(
                f"{type(self).__name__}: closing_direction must be true or false, got {closing_direction!r} "
                f"({type(closing_direction).__name__})"
            )
        self.closing_direction = closing_direction
        # instance attribute: depends on the configuration
        self.provides = ("closing_direction",) if closing_direction else ()

    def forward(self, batch: Batch) -> dict[str, Tensor]:  # pragma: no cover - abstract
        raise NotImplementedError

    @torch.no_grad()
    def predict(self, batch: Batch) -> dict[str, Tensor]:
        """:meth:`forward` in eval mode without autograd (the mode is restored afterwards)."""
        with eval_mode(self):
            return self(batch)


class LearnedNormalSource(NormalSource):
    """Bae-style normal network: image -> normals + concentration ``kappa`` at full resolution.

    An encoder (timm ``features_only`` CNN, randomly initialised; default ``resnet18``, light
    enough for CPU) and a U-Net-style decoder: starting from the deepest feature map, each stage
    upsamples bilinearly to the next skip's exact size (odd image sizes work), concatenates the
    skip and applies two 3x3 conv-BN-LeakyReLU blocks; a last bilinear upsampling to ``(H, W)``
    and a 3x3 + 1x1 conv give 4 channels ``x``. Output (Bae et al. 2021)::

        normals = x[:3] / |x[:3]|            (graspkit convention: OpenCV camera frame, outward)
        kappa   = ELU(x[3]) + 1 + 0.01       (> 0.01)

    The network learns the convention of the ground truth it is trained on (graspkit's); the
    image is used as given (no ImageNet normalisation inside).

    Args:
        backbone: a timm model name with ``features_only`` support producing NCHW maps.
        decoder_channels: output channels of the decoder stages, deepest first; one per skip
            level (``len(encoder levels) - 1``). Default: half the skip's channels, at least 32.
        backbone_kwargs: extra keyword arguments for ``timm.create_model``.
        cos_skip: skip threshold of the NLL loss.
        object_weight: NLL weight of object pixels (``batch["instance"] > 0``) relative to the
            background's 1 (a weighted mean, see :func:`normal_nll_loss`). 1 is Bae et al.'s plain
            mean; > 1 keeps the table, which covers most pixels and is learned first, from
            dominating the normals where grasps are (object contacts). Needs ``"instance"`` in
            training batches when != 1; inference is unaffected.
        closing_direction: ``True`` (default, the paper's MonoGraspNet): the pipeline takes the
            closing direction ``n_x = -normal(p)`` from this network; ``False``: the normals are
            only input channels of the head, which regresses ``n_x`` itself (module docstring).
            Changes no weight: a network trained with either setting loads into the other.
    """

    consumes: ClassVar[tuple[str, ...]] = ("image",)
    trainable: ClassVar[bool] = True
    loss_options: ClassVar[tuple[str, ...]] = ("cos_skip", "object_weight")
    """Options that shape only the training loss: ``train.init.normal_source`` carries a network
    across them (fine-tuning with another object weight starts from the same weights)."""

    def __init__(
        self,
        backbone: str = "resnet18",
        decoder_channels: Sequence[int] | None = None,
        backbone_kwargs: Mapping[str, Any] | None = None,
        cos_skip: float = COS_SKIP,
        object_weight: float = 1.0,
        closing_direction: bool = True,
    ) -> None:
        super().__init__()
        self._set_closing_direction(closing_direction)
        if not (math.isfinite(float(object_weight)) and float(object_weight) >= 0):
            raise FieldError(f"object_weight: must be finite and >= 0, got {object_weight!r}")
        self.object_weight = float(object_weight)

        self.encoder = build_backbone(backbone, in_chans=3, features_only=True, **dict(backbone_kwargs or {}))
        channels = list(self.encoder.feature_info.channels())
        skips = channels[:-1][::-1]
        if decoder_channels is None:
            decoder_channels = [max(32, c // 2) for c in skips]
        decoder_channels = [int(c) for c in decoder_channels]
        if len(decoder_channels) != len(skips):
            raise ShapeError(
                f"decoder_channels: {backbone} has {len(skips)} skip levels, got {len(decoder_channels)} channels"
            )
        stages = []
        prev = channels[-1]
        for skip_c, out_c in zip(skips, decoder_channels):
            stages.append(nn.Sequential(conv_bn_act(prev + skip_c, out_c), conv_bn_act(out_c, out_c)))
            prev = out_c
        self.decoder = nn.ModuleList(stages)
        self.head = nn.Sequential(
            nn.Conv2d(prev, prev, 3, padding=1), nn.LeakyReLU(0.1, inplace=True), nn.Conv2d(prev, 4, 1)
        )
        self.cos_skip = float(cos_skip)

    def forward(self, batch: Batch) -> dict[str, Tensor]:
        """``{"normals": (B, 3, H, W) unit, "kappa": (B, 1, H, W) > 0.01}`` from ``batch["image"]``."""
        image = _get(batch, "image", type(self).__name__)
        _check_map(image, 3, 'batch["image"]')
        feats = self.encoder(image)
        x = feats[-1]
        for stage, skip in zip(self.decoder, feats[:-1][::-1]):
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = stage(torch.cat([x, skip], dim=1))
        x = F.interpolate(x, size=image.shape[-2:], mode="bilinear", align_corners=False)
        x = self.head(x)
        normals = F.normalize(x[:, :3], dim=1, eps=1e-12)
        kappa = F.elu(x[:, 3:]) + 1.0 + KAPPA_MIN
        return {"normals": normals, "kappa": kappa}

    def loss(self, outputs: Mapping[str, Tensor], batch: Batch) -> Tensor:
        """:func:`normal_nll_loss` of ``batch["normals"]`` (masked by ``batch["normal_valid"]``
        if present, else every pixel) under ``outputs``; object pixels (``batch["instance"] > 0``)
        weighted by ``object_weight`` when it is not 1."""
        who = f"{type(self).__name__}.loss"
        gt = _get(batch, "normals", who)
        valid = _get(batch, "normal_valid", who) if "normal_valid" in batch else None
        weight = None
        if self.object_weight != 1.0:
            instance = _get(batch, "instance", who)
            weight = torch.where(torch.as_tensor(instance) > 0, self.object_weight, 1.0).to(gt.dtype)
        return normal_nll_loss(
            outputs["normals"], outputs["kappa"], gt, valid, cos_skip=self.cos_skip, pixel_weight=weight
        )


class FromDepthNormalSource(NormalSource):
    """Normals computed from a depth map (ground truth or sensor) and the intrinsics.

    See :func:`normals_from_depth`. Produces ``"normals"`` and ``"valid"``; not trainable.

    Args:
        depth_key: batch key of the depth map: ``"depth"`` (ground truth) or ``"sensor_depth"``.
        max_relative_jump: optional depth-discontinuity threshold (fraction of the depth).
        closing_direction: ``True`` (default, the paper's pipeline): the closing direction is
            ``n_x = -normal(p)`` of these normals; ``False``: they are only input channels of the
            head, which regresses ``n_x`` (module docstring).
    """

    consumes: ClassVar[tuple[str, ...]] = ("depth", "K")

    def __init__(
        self, depth_key: str = "depth", max_relative_jump: float | None = None, closing_direction: bool = True
    ) -> None:
        super().__init__()
        self._set_closing_direction(closing_direction)
        if depth_key not in ("depth", "sensor_depth"):
            raise FieldError(f"depth_key: expected 'depth' or 'sensor_depth', got {depth_key!r}")
        if max_relative_jump is not None and not max_relative_jump > 0:
            raise FieldError(f"max_relative_jump: must be > 0 or None, got {max_relative_jump}")
        self.depth_key = depth_key
        self.max_relative_jump = max_relative_jump
        self.consumes = (depth_key, "K")  # instance attribute: depends on the configuration

    def forward(self, batch: Batch) -> dict[str, Tensor]:
        who = type(self).__name__
        depth = _get(batch, self.depth_key, who)
        K = _get(batch, "K", who)
        normals, valid = normals_from_depth(depth, K, max_relative_jump=self.max_relative_jump)
        return {"normals": normals, "valid": valid}


class OracleNormalSource(NormalSource):
    """Ground-truth normals from the batch (``"normals"``, plus ``"valid"`` from
    ``batch["normal_valid"]`` when present). Checks that they are unit where valid.

    Args:
        closing_direction: ``True`` (default, the paper's pipeline): the closing direction is
            ``n_x = -normal(p)`` of the ground truth; ``False``: the ground-truth normals are only
            input channels of the head, which regresses ``n_x`` (module docstring). The diagnosis
            ladder gives its oracle normals the setting of the pipeline they replace.
    """

    consumes: ClassVar[tuple[str, ...]] = ("normals",)

    def __init__(self, closing_direction: bool = True) -> None:
        super().__init__()
        self._set_closing_direction(closing_direction)

    def forward(self, batch: Batch) -> dict[str, Tensor]:
        who = type(self).__name__
        normals = _get(batch, "normals", who)
        _check_map(normals, 3, 'batch["normals"]')
        out = {"normals": normals}
        valid = None
        if "normal_valid" in batch:
            valid = _as_mask(_get(batch, "normal_valid", who), normals, 'batch["normal_valid"]')
            out["valid"] = valid
        _check_unit_map(normals, _as_mask(valid, normals, "valid"), 'batch["normals"]')
        return out


class NoNormalSource(NormalSource):
    """No normals (the paper's "DWA-Net w/o normal" ablation): produces nothing, so keypoint
    crops have only the 3 RGB channels and ``n_x`` must come from elsewhere (e.g. the head).

    Args:
        closing_direction: accepted for symmetry with the other sources and meaningless here:
            only ``False`` (the default) is valid, a source without normals provides no field.
    """

    produces: ClassVar[tuple[str, ...]] = ()
    provides: ClassVar[tuple[str, ...]] = ()
    out_channels: ClassVar[int] = 0
    closing_direction: bool = False

    def __init__(self, closing_direction: bool = False) -> None:
        super().__init__()
        if closing_direction is not False:
            raise ConfigError(
                f"NoNormalSource: closing_direction must be false (a source without normals cannot provide n_x; "
                f"the head regresses it), got {closing_direction!r}"
            )

    def forward(self, batch: Batch) -> dict[str, Tensor]:
        return {}


__all__ = [
    "COS_SKIP",
    "KAPPA_MIN",
    "FromDepthNormalSource",
    "LearnedNormalSource",
    "NoNormalSource",
    "NormalSource",
    "OracleNormalSource",
    "expected_angular_error",
    "normal_nll_loss",
    "normals_from_depth",
]

"""Keypoint detectors: image -> 2D grasp keypoints ``p`` with scores.

* :class:`HeatmapDetector` — the MonoGraspNet Keypoint-Network: the CenterNet/GKNet
  centre-point heatmap branch (timm backbone, upsampling neck, heatmap head) trained with the
  CornerNet focal loss (:func:`graspkit.components.losses.focal_loss`) and decoded with a
  3x3 max-pool NMS followed by top-k (:func:`decode_heatmap`).
* :class:`OracleDetector` — returns the ground-truth keypoints of a batch (ablations, tests).

Pixel <-> heatmap-cell convention and targets: :mod:`graspkit.data.heatmaps`, the one home
shared with the dataset. In short, cell ``(i, j)`` = ``(row, column)`` of a stride-``s`` heatmap
is centred on pixel ``(u, v) = (j * s, i * s)`` (OpenCV pixel centres), which is where the
stride-2 "same"-padded convolutions of the backbone sample; a ``(H, W)`` image has a
``(ceil(H / s), ceil(W / s))`` heatmap; targets are
:func:`graspkit.data.heatmaps.render_heatmap_targets`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from graspkit.components.backbones import build_backbone
from graspkit.components.layers import eval_mode, halve_resolution
from graspkit.components.losses import focal_loss
from graspkit.core.checks import check_finite
from graspkit.core.errors import ConfigError, FieldError, ShapeError
from graspkit.data.heatmaps import as_keypoint_mask, cell_to_pixel, check_stride, heatmap_shape, instance_at_cells

__all__ = [
    "HEATMAP_PRIOR_BIAS",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "Detections",
    "HeatmapDetector",
    "OracleDetector",
    "check_nms_kernel",
    "decode_heatmap",
]

HEATMAP_PRIOR_BIAS = -2.19
"""Initial bias of the heatmap logit (CenterNet): ``sigmoid(-2.19) ~= 0.1`` prior probability."""

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


# --------------------------------------------------------------------------- decoding
@dataclass(frozen=True)
class Detections:
    """Keypoints detected in one image, best first.

    Attributes:
        keypoints: ``(K, 2)`` float pixels ``(u, v)``, OpenCV convention (module docstring).
        scores: ``(K,)`` confidences in ``[0, 1]``, non-increasing.
    """

    keypoints: torch.Tensor
    scores: torch.Tensor

    def __post_init__(self) -> None:
        if self.keypoints.ndim != 2 or self.keypoints.shape[1] != 2:
            raise ShapeError(f"keypoints: expected shape (K, 2), got {tuple(self.keypoints.shape)}")
        if tuple(self.scores.shape) != (self.keypoints.shape[0],):
            raise ShapeError(f"scores: expected shape ({self.keypoints.shape[0]},), got {tuple(self.scores.shape)}")

    def __len__(self) -> int:
        return int(self.keypoints.shape[0])


def decode_heatmap(
    heatmap_probs: torch.Tensor, top_k: int = 100, threshold: float = 0.1, stride: int = 4, nms_kernel: int = 3
) -> list[Detections]:
    """Peaks of heatmap probabilities: ``k x k`` max-pool NMS, batched top-k, then a score threshold.

    A cell is a peak iff it equals the maximum of its ``k x k`` neighbourhood (CenterNet ``_nms``,
    ``k = 3``; cells of a plateau of equal maxima are all kept); ``k = 1`` keeps every cell, so
    the detections are the ``top_k`` best cells, adjacent ones included. The ``top_k`` highest
    peaks per image are taken with one batched ``topk`` and those with ``score >= threshold`` are
    returned; non-peak cells never are, whatever the threshold. Cell ``(i, j)`` maps to pixel
    ``(j * s, i * s)`` (:func:`graspkit.data.heatmaps.cell_to_pixel`).

    Args:
        heatmap_probs: ``(B, 1, h, w)`` probabilities (sigmoid of the logits).
        top_k: maximum number of detections per image (``>= 1``).
        threshold: minimum score of a returned detection.
        stride: output stride ``s`` of the heatmap, in pixels.
        nms_kernel: odd window ``k >= 1`` of the max-pool suppression, in cells (``k s`` pixels).
    Returns:
        ``B`` :class:`Detections`, keypoints and scores on the heatmap's device and dtype.
    """
    if heatmap_probs.ndim != 4 or heatmap_probs.shape[1] != 1:
        raise ShapeError(f"heatmap_probs: expected shape (B, 1, h, w), got {tuple(heatmap_probs.shape)}")
    if isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1:
        raise ConfigError(f"top_k: expected a positive integer, got {top_k!r}")
    if not math.isfinite(threshold):
        raise ConfigError(f"threshold: expected a finite number, got {threshold!r}")
    check_stride(stride)
    check_nms_kernel(nms_kernel)
    check_finite(heatmap_probs, "heatmap_probs")
    B, _, h, w = heatmap_probs.shape
    probs = heatmap_probs.detach()
    pooled = F.max_pool2d(probs, kernel_size=nms_kernel, stride=1, padding=nms_kernel // 2)
    # Non-peaks get -inf so no threshold lets them through.
    peaks = torch.where(pooled == probs, probs, torch.full_like(probs, -math.inf)).reshape(B, h * w)
    scores, index = peaks.topk(min(top_k, h * w), dim=1)  # sorted, best first
    rows = torch.div(index, w, rounding_mode="floor")
    cols = index - rows * w
    keypoints = cell_to_pixel(torch.stack((cols, rows), dim=-1).to(probs.dtype), stride)
    keep = scores >= threshold  # a prefix of each row (scores are sorted)
    counts = keep.sum(dim=1).tolist()
    kps = keypoints[keep].split(counts)
    scs = scores[keep].split(counts)
    return [Detections(k, s) for k, s in zip(kps, scs, strict=True)]


def check_nms_kernel(nms_kernel: Any) -> None:
    """Raise :class:`ConfigError` unless ``nms_kernel`` is an odd integer ``>= 1``."""
    if isinstance(nms_kernel, bool) or not isinstance(nms_kernel, int) or nms_kernel < 1 or nms_kernel % 2 == 0:
        raise ConfigError(f"nms_kernel: expected an odd integer >= 1 (cells), got {nms_kernel!r}")


# --------------------------------------------------------------------------- networks
def _upsample2_aligned(x: torch.Tensor) -> torch.Tensor:
    """Bilinear x2 upsampling consistent with the ``u = j * s`` cell convention.

    Fine cell ``j'`` reads coarse coordinate ``j' / 2`` (``align_corners=True`` onto ``2n - 1``
    samples); the last row/column, half a coarse cell past the last centre, is replicated.
    """
    h, w = x.shape[-2:]
    y = F.interpolate(x, size=(2 * h - 1, 2 * w - 1), mode="bilinear", align_corners=True)
    return F.pad(y, (0, 1, 0, 1), mode="replicate")


def _conv_bn_relu(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def output_branch(cin: int, hidden: int, cout: int) -> nn.Sequential:
    """The CenterNet output branch on a neck feature: ``3x3 conv, ReLU, 1x1 conv`` to ``cout``
    channels (state-dict keys ``0.*`` and ``2.*``); the heatmap, objectness and field maps use it."""
    return nn.Sequential(nn.Conv2d(cin, hidden, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(hidden, cout, 1))


def neck_levels(backbone: nn.Module, stride: int, name: str, deepest: int = 32
                ) -> tuple[tuple[int, ...], list[int], tuple[int, ...]]:  # fmt: skip
    """The levels of a timm ``features_only`` backbone that an upsampling neck to ``stride`` uses.

    Returns:
        ``(levels, channels, reductions)``: indices into the backbone's feature list whose
        reductions double from ``stride`` to ``deepest``, their channel counts and reductions.
    Raises:
        ConfigError: ``stride`` is not a reduction of the backbone, or the reductions do not double.
    """
    all_reductions = list(backbone.feature_info.reduction())
    if stride not in all_reductions or max(all_reductions) > deepest:
        raise ConfigError(
            f"stride: {stride} is not a feature reduction of backbone {name!r} "
            f"(available: {all_reductions}, at most {deepest})"
        )
    levels = tuple(i for i, r in enumerate(all_reductions) if r >= stride)
    used = [all_reductions[i] for i in levels]
    if used != [stride * 2**k for k in range(len(used))] or used[-1] != deepest:
        raise ConfigError(
            f"backbone: {name!r} feature reductions {all_reductions} do not double from stride {stride} "
            f"to {deepest}, which the upsampling neck needs"
        )
    channels = [int(backbone.feature_info.channels()[i]) for i in levels]
    return levels, channels, tuple(all_reductions[i] for i in levels)


def neck_forward(feats: list[torch.Tensor], lateral: nn.ModuleList, fuse: nn.ModuleList) -> torch.Tensor:
    """The IDA-style upsampling neck: from the deepest feature, aligned bilinear x2
    (:func:`_upsample2_aligned`), add the 1x1 lateral projection of the next finer feature,
    3x3 conv-BN-ReLU; down to the finest of ``feats`` (the output stride)."""
    y = fuse[-1](lateral[-1](feats[-1]))
    for level in range(len(feats) - 2, -1, -1):
        y = fuse[level](_upsample2_aligned(y) + lateral[level](feats[level]))
    return y


class HeatmapDetector(nn.Module):
    """Keypoint heatmap detector (MonoGraspNet Keypoint-Network: CenterNet/GKNet centre-point branch).

    Architecture: a timm backbone with ``features_only=True`` (random init, nothing is
    downloaded) -> an IDA-style upsampling neck (from stride 32: aligned bilinear x2, add a 1x1
    lateral projection of the backbone feature at that stride, 3x3 conv-BN-ReLU; repeated down
    to the output stride) -> heatmap head ``3x3 conv, ReLU, 1x1 conv`` to one logit channel,
    its bias initialised to :data:`HEATMAP_PRIOR_BIAS` (CenterNet).

    Input images are RGB floats in ``[0, 1]``; the module normalises them itself with the
    ImageNet mean/std (``normalize=True``, the statistics timm backbones are trained with), so
    callers never do. Images whose size is not a multiple of 32 are zero-padded at the bottom
    and right (after normalisation, i.e. with the mean colour) and the heatmap is cropped back
    to ``(ceil(H / s), ceil(W / s))``; padding at the bottom/right keeps the cell convention of
    the module docstring unchanged.

    Defaults are a light CPU model (``resnet18``, stride 4, 64 channels); the paper setting
    (CenterNet DLA-34, head width 256) is :attr:`PAPER_OPTIONS`.

    Args:
        backbone: timm model name (any model supporting ``features_only`` with reductions
            up to 32, e.g. ``"resnet18"``, ``"dla34"``, ``"convnext_atto"``).
        stride: output stride of the heatmap on the network's input; one of the backbone's
            feature reductions.
        downsample: ``1`` or ``2``: the network reads the image at ``1 / downsample`` resolution
            (:func:`~graspkit.components.layers.halve_resolution`), so the heatmap's stride in image
            pixels, :attr:`stride`, is ``stride * downsample`` (``data.heatmap_stride`` must match).
        neck_channels: channels of the upsampling neck.
        head_channels: channels of the head's 3x3 conv.
        alpha, beta: focal-loss exponents (CornerNet: 2 and 4).
        normalize: apply ImageNet normalisation inside :meth:`forward`.
        objectness_weight: ``0`` (default, the paper's detector) or the weight ``lambda`` of an
            objectness branch: a second head of the same shape on the neck predicts, per heatmap
            cell, whether the cell's centre pixel shows an object (``instance > 0`` at pixel
            ``(j * s, i * s)``, :func:`graspkit.data.heatmaps.instance_at_cells`; table and empty
            pixels are negatives). It is trained with the mean binary cross-entropy over all cells,
            added to the focal loss as ``focal + lambda * BCE``. Every pixel of every image is a
            label, so it is far denser supervision than the keypoint peaks, and it is what the
            detector lacked: on the single-object protocol about half of the bundled detector's top 5
            detections lay on the bare table.
        objectness_power: ``gamma >= 0``: with the branch, a detection's score is
            ``sigmoid(heatmap) * sigmoid(objectness) ** gamma`` (:meth:`score_map`), so peaks on cells
            the branch calls table are demoted before NMS and top-k; ``0`` scores by the heatmap
            alone (the branch then only shapes the shared features). Ignored without the branch.
        nms_kernel: the peak-suppression window of :meth:`detect`, in cells (:func:`decode_heatmap`):
            ``3`` is CenterNet's; ``1`` returns the best cells even when adjacent, so a small object
            that has one or two 3 x 3 peaks still fills the ``top_k`` best detections.
    """

    consumes: ClassVar[tuple[str, ...]] = ("image",)
    produces: ClassVar[tuple[str, ...]] = ("keypoints", "scores")
    provides: ClassVar[tuple[str, ...]] = ("keypoint",)
    PAPER_OPTIONS: ClassVar[dict[str, Any]] = {
        "backbone": "dla34",
        "stride": 4,
        "neck_channels": 64,
        "head_channels": 256,
    }
    PAD_MULTIPLE: ClassVar[int] = 32
    branch_options: ClassVar[tuple[str, ...]] = ("objectness_weight",)
    """Options that only add the objectness branch (:func:`~graspkit.pipeline.checkpoint.load_component_weights`
    lets ``train.init.detector`` differ in them: a detector trained without the branch is fine-tuned with it)."""
    branch_prefixes: ClassVar[tuple[str, ...]] = ("objectness.",)
    """State-dict prefixes of the branch's weights."""
    inference_options: ClassVar[tuple[str, ...]] = ("objectness_power", "nms_kernel")
    """Options that shape only the decoding, not the weights (``train.init`` may change them)."""

    def __init__(
        self,
        backbone: str = "resnet18",
        stride: int = 4,
        neck_channels: int = 64,
        head_channels: int = 64,
        alpha: float = 2.0,
        beta: float = 4.0,
        normalize: bool = True,
        downsample: int = 1,
        objectness_weight: float = 0.0,
        objectness_power: float = 1.0,
        nms_kernel: int = 3,
    ) -> None:
        super().__init__()
        check_stride(stride)
        check_nms_kernel(nms_kernel)
        self.nms_kernel = int(nms_kernel)
        for key, value in (("objectness_weight", objectness_weight), ("objectness_power", objectness_power)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"{key}: expected a finite number >= 0, got {value!r}")
        if downsample not in (1, 2) or isinstance(downsample, bool):
            raise ConfigError(f"downsample: must be 1 or 2, got {downsample!r}")
        self.downsample = int(downsample)
        self.backbone = build_backbone(backbone, features_only=True)
        self.levels, channels, self.reductions = neck_levels(self.backbone, stride, backbone, self.PAD_MULTIPLE)
        self.stride = stride * self.downsample  # of the heatmap, in image pixels
        self.alpha, self.beta = float(alpha), float(beta)
        self.normalize = bool(normalize)
        self.backbone_name = backbone

        self.lateral = nn.ModuleList(nn.Conv2d(c, neck_channels, 1) for c in channels)
        self.fuse = nn.ModuleList(_conv_bn_relu(neck_channels, neck_channels) for _ in channels)
        self.head = output_branch(neck_channels, head_channels, 1)
        nn.init.constant_(self.head[-1].bias, HEATMAP_PRIOR_BIAS)
        self.objectness_weight = float(objectness_weight)
        self.objectness_power = float(objectness_power)
        self.objectness: nn.Module | None = None
        if self.objectness_weight > 0:
            self.objectness = output_branch(neck_channels, head_channels, 1)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).reshape(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).reshape(1, 3, 1, 1), persistent=False)

    def forward(self, image: torch.Tensor) -> dict[str, torch.Tensor]:
        """Heatmap logits of a batch of images.

        Args:
            image: ``(B, 3, H, W)`` RGB floats in ``[0, 1]``, any ``H, W >= 1``.
        Returns:
            ``{"heatmap": (B, 1, ceil(H / s), ceil(W / s)) logits}`` (apply a sigmoid for
            probabilities), plus ``"objectness"`` logits of the same shape with the objectness branch.
        """
        _check_image(image)
        H, W = image.shape[-2:]
        x = (image - self.mean.to(image.dtype)) / self.std.to(image.dtype) if self.normalize else image
        if self.downsample == 2:
            x = halve_resolution(x)
        m = self.PAD_MULTIPLE
        x = F.pad(x, (0, -x.shape[-1] % m, 0, -x.shape[-2] % m))
        all_feats = self.backbone(x)
        y = neck_forward([all_feats[i] for i in self.levels], self.lateral, self.fuse)
        h, w = heatmap_shape((H, W), self.stride)
        out = {"heatmap": self.head(y)[..., :h, :w]}
        if self.objectness is not None:
            out["objectness"] = self.objectness(y)[..., :h, :w]
        return out

    def score_map(self, outputs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Detection scores ``(B, 1, h, w)`` in ``[0, 1]`` from :meth:`forward`'s outputs:
        ``sigmoid(heatmap)``, times ``sigmoid(objectness) ** objectness_power`` with the branch."""
        probs = torch.sigmoid(outputs["heatmap"])
        if self.objectness is not None and self.objectness_power > 0:
            probs = probs * torch.sigmoid(outputs["objectness"]) ** self.objectness_power
        return probs

    def loss(self, outputs: Mapping[str, torch.Tensor], batch: Mapping[str, Any]) -> torch.Tensor:
        """CornerNet focal loss of ``outputs["heatmap"]`` against ``batch["heatmap"]`` targets.

        ``batch["heatmap"]`` is ``(B, 1, ceil(H / s), ceil(W / s))`` in ``[0, 1]`` with peaks 1 (see
        :func:`graspkit.data.heatmaps.render_heatmap_targets`, which the dataset's ``heatmap`` item
        is); an optional ``batch["heatmap_mask"]`` weights cells. With the objectness branch,
        ``objectness_weight`` times the mean binary cross-entropy of ``outputs["objectness"]``
        against ``batch["instance"] (B, H, W)`` at the cell centres (object = ``instance > 0``) is
        added (:meth:`loss_terms` has both terms).
        """
        return sum(self.loss_terms(outputs, batch).values())  # type: ignore[return-value]

    def loss_terms(self, outputs: Mapping[str, torch.Tensor], batch: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        """The weighted terms of :meth:`loss`: ``{"focal"}``, plus ``{"objectness"}`` with the branch."""
        needed = [("heatmap", outputs), ("heatmap", batch)]
        if self.objectness is not None:
            needed += [("objectness", outputs), ("instance", batch)]
        for key, src in needed:
            if key not in src:
                who = "outputs" if src is outputs else "batch"
                raise FieldError(f"{who}: missing field {key!r} (have {sorted(src)})")
        mask = batch.get("heatmap_mask")
        terms = {"focal": focal_loss(outputs["heatmap"], batch["heatmap"], alpha=self.alpha, beta=self.beta, mask=mask)}
        if self.objectness is not None:
            obj = outputs["objectness"]
            inst = torch.as_tensor(batch["instance"]).to(obj.device)
            if inst.ndim != 3 or inst.shape[0] != obj.shape[0]:
                raise ShapeError(f"batch['instance']: expected shape ({obj.shape[0]}, H, W), got {tuple(inst.shape)}")
            target = (instance_at_cells(inst, self.stride) > 0)[:, None].to(obj.dtype)
            if tuple(target.shape) != tuple(obj.shape):
                raise ShapeError(
                    f"batch['instance']: its cells {tuple(target.shape[-2:])} at stride {self.stride} do not match the "
                    f"heatmap's {tuple(obj.shape[-2:])}"
                )
            bce = F.binary_cross_entropy_with_logits(obj, target)
            terms["objectness"] = self.objectness_weight * bce
        return terms

    @torch.no_grad()
    def detect(self, image: torch.Tensor, *, top_k: int = 100, threshold: float = 0.1) -> list[Detections]:
        """Keypoints per image (eval mode for the pass; the previous train/eval mode is restored).

        Args:
            image: ``(B, 3, H, W)`` RGB floats in ``[0, 1]``.
            top_k, threshold: see :func:`decode_heatmap`.
        Returns:
            ``B`` :class:`Detections` with keypoints in input-image pixels ``(u, v)``.
        """
        with eval_mode(self):
            probs = self.score_map(self.forward(image))
        return decode_heatmap(probs, top_k=top_k, threshold=threshold, stride=self.stride, nms_kernel=self.nms_kernel)


def _check_image(image: torch.Tensor) -> None:
    if not isinstance(image, torch.Tensor) or image.ndim != 4 or image.shape[1] != 3:
        shape = tuple(getattr(image, "shape", ()))
        raise ShapeError(f"image: expected shape (B, 3, H, W), got {shape}")
    if not image.is_floating_point():
        raise FieldError(f"image: expected RGB floats in [0, 1], got dtype {image.dtype} (use image.float() / 255)")
    check_finite(image, "image")
    lo, hi = torch.aminmax(image.detach())
    if float(lo) < 0.0 or float(hi) > 1.0:
        raise FieldError(f"image: expected RGB floats in [0, 1], got range [{float(lo):g}, {float(hi):g}]")


class OracleDetector(nn.Module):
    """Ground-truth keypoints as detections (score 1), for ablations and tests.

    Reads ``batch["keypoints"]`` ``(B, Kmax, 2)`` pixels ``(u, v)`` and ``batch["keypoint_mask"]``
    ``(B, Kmax)`` bool; returns the masked keypoints of each image in their batch order. It has
    no parameters and no forward pass.
    """

    consumes: ClassVar[tuple[str, ...]] = ("keypoints",)  # with its keypoint_mask
    produces: ClassVar[tuple[str, ...]] = ("keypoints", "scores")
    provides: ClassVar[tuple[str, ...]] = ("keypoint",)

    def __init__(self) -> None:
        super().__init__()

    def detect(
        self,
        image: torch.Tensor | None = None,
        *,
        top_k: int = 100,
        threshold: float = 0.1,
        batch: Mapping[str, Any],
    ) -> list[Detections]:
        """The valid ground-truth keypoints of each image.

        Args:
            image: optional ``(B, 3, H, W)``; only its batch size is checked against the batch.
            top_k: keep the first ``top_k`` valid keypoints of each image (in batch order).
            threshold: as in :func:`decode_heatmap`; every score is 1, so only ``threshold > 1``
                removes anything.
            batch: mapping with ``"keypoints"`` and ``"keypoint_mask"``.
        Returns:
            ``B`` :class:`Detections` (keypoints in the batch's dtype, float32 for integers).
        """
        for key in ("keypoints", "keypoint_mask"):
            if key not in batch:
                raise FieldError(f"batch: missing field {key!r} (have {sorted(batch)})")
        if isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 1:
            raise ConfigError(f"top_k: expected a positive integer, got {top_k!r}")
        keypoints = torch.as_tensor(batch["keypoints"])
        if keypoints.ndim != 3 or keypoints.shape[-1] != 2:
            raise ShapeError(f"batch['keypoints']: expected shape (B, Kmax, 2), got {tuple(keypoints.shape)}")
        if not keypoints.is_floating_point():
            keypoints = keypoints.to(torch.float32)
        mask = as_keypoint_mask(batch["keypoint_mask"], tuple(keypoints.shape[:2]), "batch['keypoint_mask']")
        mask = mask.to(keypoints.device)
        if image is not None and image.shape[0] != keypoints.shape[0]:
            raise ShapeError(f"batch['keypoints']: has {keypoints.shape[0]} images but image has {image.shape[0]}")
        check_finite(keypoints[mask], "batch['keypoints'] (where keypoint_mask)")
        # Rank of each valid keypoint within its image; keep ranks < top_k (vectorised).
        rank = torch.cumsum(mask.to(torch.int64), dim=1) - 1
        keep = mask & (rank < top_k) & (threshold <= 1.0)
        counts = keep.sum(dim=1).tolist()
        kps = keypoints[keep].split(counts)
        return [Detections(k, torch.ones(len(k), dtype=k.dtype, device=k.device)) for k in kps]

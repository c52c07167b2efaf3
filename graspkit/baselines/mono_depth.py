"""Monocular metric depth, trained by graspkit on its own generated scenes (the NeWCRFs stand-in).

MonoGraspNet compares against "NeWCRFs monocular depth + Contact-GraspNet" (Zhai et al., MonoGraspNet, experiments).
No weights are downloaded here: :class:`MonoDepthNet` is a light encoder-decoder trained from
scratch on graspkit scenes by :func:`train_mono_depth`; :func:`predict_depth` gives metric depth
that :class:`graspkit.baselines.depth_grasps.DepthGraspPipeline` (``depth_source="mono"``) feeds to
the geometric grasp detector.

Network: a timm ``features_only`` encoder (default ``resnet18``, ``pretrained=False``) and a
U-Net-style decoder (each stage upsamples bilinearly to the next skip's size, concatenates it and
applies two 3x3 conv-BN-LeakyReLU blocks; a final upsampling to ``(H, W)`` and 3x3 + 1x1 convs give
one channel ``x``). The output is bounded metric depth, in log space::

    log d = log d_min + (log d_max - log d_min) * sigmoid(x),     d in (d_min, d_max)

(``min_depth`` 0.1 m, ``max_depth`` 3.0 m by default; NeWCRFs and BTS bound their depth the same way
with ``max_depth * sigmoid(x)``; the log-space form keeps relative resolution at short range). The
image is used as the dataset gives it (sRGB / 255 in ``[0, 1]``, no ImageNet normalisation).

Loss: the scale-invariant log loss of Eigen et al. (NIPS 2014) in the form NeWCRFs and BTS train
with (``silog_loss`` in both codebases): with ``g_i = log d_hat_i - log d_i`` over the valid pixels
(``d_i > 0``) of the *whole batch*,

    L_silog = scale * sqrt( mean(g^2) - lambda * mean(g)^2 ),   lambda = 0.85, scale = 10

(``lambda = 1`` would make the loss blind to a global scale error; Eigen et al. used 0.5 without
the square root; 0.85 is the NeWCRFs / BTS ``variance_focus``). ``mean(g^2) - lambda mean(g)^2 >=
(1 - lambda) mean(g^2) >= 0``; the argument is clamped at ``eps`` [1e-8] so the gradient stays
finite at a perfect prediction. Optionally ``+ l1_weight * mean |d_hat - d|`` (metres).

Metric depth from one image is only metric for cameras like those of the training data (graspkit
scenes: fixed vertical field of view per config, camera 0.45-0.6 m from the table); that is a
limit of the baseline, as it is of NeWCRFs.

Saved models are a folder with ``model.safetensors`` (the state dict) and ``config.json``
(:class:`MonoDepthConfig` plus the training settings and loss history); :func:`load_mono_depth`
rebuilds the network from both.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from pydantic import BaseModel, ConfigDict, Field, model_validator
from torch import Tensor, nn

from graspkit.components.layers import conv_bn_act, eval_mode
from graspkit.core.errors import ConfigError, FieldError, NonFiniteError, ParameterError, ShapeError

__all__ = [
    "CONFIG_FILE",
    "WEIGHTS_FILE",
    "MonoDepthConfig",
    "MonoDepthDataset",
    "MonoDepthNet",
    "MonoDepthTrainResult",
    "load_mono_depth",
    "mono_depth_loss",
    "predict_depth",
    "save_mono_depth",
    "silog_loss",
    "train_mono_depth",
]

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
SILOG_LAMBDA = 0.85
"""``variance_focus`` of NeWCRFs / BTS."""
SILOG_SCALE = 10.0
"""The factor NeWCRFs / BTS multiply the square-rooted loss by."""


class MonoDepthError(ParameterError):
    """A bad argument of the monocular-depth baseline (a model folder that is not one, ...)."""


class MonoDepthConfig(BaseModel):
    """Architecture of :class:`MonoDepthNet` (saved with the weights).

    Attributes:
        backbone: timm model name with ``features_only`` support (randomly initialised).
        decoder_channels: decoder stage widths, deepest first, one per skip level; default half the
            skip's channels, at least 32.
        min_depth, max_depth: output range (m), ``0 < min_depth < max_depth``.
        backbone_kwargs: extra ``timm.create_model`` arguments.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    backbone: str = "resnet18"
    decoder_channels: tuple[int, ...] | None = None
    min_depth: float = Field(0.1, gt=0.0)
    max_depth: float = Field(3.0, gt=0.0)
    backbone_kwargs: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _ordered(self) -> MonoDepthConfig:
        if not self.min_depth < self.max_depth:
            raise ValueError(f"min_depth ({self.min_depth}) must be below max_depth ({self.max_depth})")
        return self


class MonoDepthNet(nn.Module):
    """Image ``(B, 3, H, W)`` in ``[0, 1]`` -> metric depth ``(B, 1, H, W)`` (module docstring).

    Args:
        config: the architecture (default :class:`MonoDepthConfig()`).
        **overrides: fields of :class:`MonoDepthConfig` replacing ``config``'s.

    Raises:
        ConfigError: a bad configuration (including a timm model without ``features_only``).
    """

    def __init__(self, config: MonoDepthConfig | None = None, **overrides: Any) -> None:
        super().__init__()
        base = config or MonoDepthConfig()
        if overrides:
            try:
                base = MonoDepthConfig.model_validate({**base.model_dump(), **overrides})
            except Exception as exc:  # pydantic.ValidationError
                raise ConfigError(f"MonoDepthNet: {exc}") from exc
        self.config = base
        from graspkit.components.backbones import build_backbone

        self.encoder = build_backbone(base.backbone, in_chans=3, features_only=True, **base.backbone_kwargs)
        channels = list(self.encoder.feature_info.channels())
        skips = channels[:-1][::-1]
        dec = base.decoder_channels or tuple(max(32, c // 2) for c in skips)
        if len(dec) != len(skips):
            raise ConfigError(f"decoder_channels: {base.backbone} has {len(skips)} skip levels, got {len(dec)}")
        stages, prev = [], channels[-1]
        for skip_c, out_c in zip(skips, dec):
            stages.append(nn.Sequential(conv_bn_act(prev + skip_c, int(out_c)), conv_bn_act(int(out_c), int(out_c))))
            prev = int(out_c)
        self.decoder = nn.ModuleList(stages)
        self.head = nn.Sequential(
            nn.Conv2d(prev, prev, 3, padding=1), nn.LeakyReLU(0.1, inplace=True), nn.Conv2d(prev, 1, 1)
        )
        self.log_min = math.log(base.min_depth)
        self.log_max = math.log(base.max_depth)

    def forward_log(self, image: Tensor) -> Tensor:
        """``(B, 1, H, W)`` log depth (log metres) in ``(log min_depth, log max_depth)``."""
        if not isinstance(image, Tensor):
            raise FieldError(f"image: expected a torch.Tensor, got {type(image).__name__}")
        if image.ndim != 4 or image.shape[1] != 3:
            raise ShapeError(f"image: expected shape (B, 3, H, W), got {tuple(image.shape)}")
        feats = self.encoder(image)
        x = feats[-1]
        for stage, skip in zip(self.decoder, feats[:-1][::-1]):
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = stage(torch.cat([x, skip], dim=1))
        x = F.interpolate(x, size=image.shape[-2:], mode="bilinear", align_corners=False)
        x = self.head(x)
        return self.log_min + (self.log_max - self.log_min) * torch.sigmoid(x)

    def forward(self, image: Tensor) -> Tensor:
        """``(B, 1, H, W)`` metric depth (m), camera ``z``."""
        return torch.exp(self.forward_log(image))


# ---------------------------------------------------------------------------------------------
# losses
# ---------------------------------------------------------------------------------------------
def _valid_mask(target: Tensor, valid: Tensor | None) -> Tensor:
    mask = target > 0
    if valid is not None:
        if valid.dtype != torch.bool:
            raise FieldError(f"valid: must be a bool tensor, got {valid.dtype}")
        if tuple(valid.shape) != tuple(target.shape):
            raise ShapeError(f"valid: shape {tuple(valid.shape)} differs from the target's {tuple(target.shape)}")
        mask = mask & valid
    return mask


def _check_pair(pred: Tensor, target: Tensor) -> None:
    if tuple(pred.shape) != tuple(target.shape):
        raise ShapeError(f"pred: shape {tuple(pred.shape)} differs from the target's {tuple(target.shape)}")
    if not bool(torch.isfinite(target).all()):
        raise NonFiniteError("target: contains NaN or inf (use 0 for pixels without ground truth)")
    if bool((target < 0).any()):
        raise FieldError("target: negative depth (metres; 0 marks pixels without ground truth)")


def silog_loss(
    pred_log_depth: Tensor,
    target_depth: Tensor,
    valid: Tensor | None = None,
    *,
    lam: float = SILOG_LAMBDA,
    scale: float = SILOG_SCALE,
    eps: float = 1e-8,
) -> Tensor:
    """Scale-invariant log loss (Eigen et al. 2014, NeWCRFs / BTS form; module docstring).

    Args:
        pred_log_depth: predicted ``log`` depth (log metres), any shape, e.g. ``(B, 1, H, W)``.
        target_depth: ground-truth depth (m) of the same shape; ``0`` = no ground truth.
        valid: optional bool mask of the same shape (ANDed with ``target_depth > 0``).
        lam: ``lambda`` in ``[0, 1]`` (0.85).
        scale: output factor (10).
        eps: lower clamp of the square root's argument.

    Returns:
        Scalar ``scale * sqrt(max(mean(g^2) - lam * mean(g)^2, eps))`` over all valid pixels of
        the batch, ``g = pred_log_depth - log(target)``.

    Raises:
        ShapeError: shapes differ. FieldError: no valid pixel, negative target, a non-bool mask.
        NonFiniteError: a NaN / inf target. ConfigError: ``lam`` outside ``[0, 1]``.
    """
    if not 0.0 <= lam <= 1.0:
        raise ConfigError(f"lam: must lie in [0, 1], got {lam!r}")
    _check_pair(pred_log_depth, target_depth)
    mask = _valid_mask(target_depth, valid)
    if not bool(mask.any()):
        raise FieldError("silog_loss: no valid pixel (target > 0) in the batch")
    g = pred_log_depth[mask] - torch.log(target_depth[mask])
    inner = (g * g).mean() - lam * g.mean() ** 2
    return scale * torch.sqrt(torch.clamp(inner, min=eps))


def mono_depth_loss(
    pred_log_depth: Tensor,
    target_depth: Tensor,
    valid: Tensor | None = None,
    *,
    lam: float = SILOG_LAMBDA,
    l1_weight: float = 0.0,
) -> Tensor:
    """:func:`silog_loss` plus ``l1_weight * mean |exp(pred_log_depth) - target|`` (m) over valid pixels."""
    loss = silog_loss(pred_log_depth, target_depth, valid, lam=lam)
    if l1_weight < 0:
        raise ConfigError(f"l1_weight: must be >= 0, got {l1_weight!r}")
    if l1_weight > 0:
        mask = _valid_mask(target_depth, valid)
        loss = loss + l1_weight * (torch.exp(pred_log_depth[mask]) - target_depth[mask]).abs().mean()
    return loss


# ---------------------------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------------------------
class MonoDepthDataset(torch.utils.data.Dataset):
    """(scene, view) pairs of a scene-format dataset as ``{"image", "depth"}`` (no grasp labels).

    Items: ``image`` ``(3, H, W)`` float32 sRGB / 255; ``depth`` ``(1, H, W)`` float32 ground-truth
    camera ``z`` (m), 0 where nothing was hit. ``scene_id`` / ``view`` identify the item.

    Args:
        root: dataset root (``scene_XXXXXX`` folders, :mod:`graspkit.data.format`).
        object_split, style_split, layout: optional filters (as :func:`graspkit.data.format.list_scenes`).
        verify: check file checksums as they are read.

    Raises:
        SceneFormatError: ``root`` is not a dataset. MonoDepthError: no scene matches.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        *,
        object_split: str | None = None,
        style_split: str | None = None,
        layout: str | None = None,
        verify: bool = True,
    ) -> None:
        from graspkit.data.format import list_scenes, load_scene

        self.root = Path(root)
        self.verify = bool(verify)
        index = []
        for path in list_scenes(self.root, object_split=object_split, style_split=style_split, layout=layout):
            n_views = load_scene(path, verify=False).num_views
            index.extend((path, v) for v in range(n_views))
        if not index:
            raise MonoDepthError(f"MonoDepthDataset: no scene under {self.root} matches the filters")
        self._index = index

    def __len__(self) -> int:
        return len(self._index)

    def __getitem__(self, index: int) -> dict[str, Any]:
        from graspkit.data.format import load_scene

        path, v = self._index[index]
        view = load_scene(path, verify=self.verify).view(v)
        image = np.ascontiguousarray(view.rgb.transpose(2, 0, 1))
        return {
            "image": torch.from_numpy(image).to(torch.float32).div_(255.0),
            "depth": torch.from_numpy(np.ascontiguousarray(view.depth, dtype=np.float32))[None],
            "scene_id": path.name,
            "view": v,
        }


# ---------------------------------------------------------------------------------------------
# training, saving, loading, prediction
# ---------------------------------------------------------------------------------------------
@dataclass
class MonoDepthTrainResult:
    """What :func:`train_mono_depth` returns.

    Attributes:
        model: the trained network (eval mode).
        out_dir: the folder it was saved to (``None`` if not saved).
        losses: training loss of every optimisation step, in order.
        epoch_losses: mean training loss per epoch.
        seconds: wall time of the training loop (s).
    """

    model: MonoDepthNet
    out_dir: Path | None
    losses: list[float] = field(default_factory=list)
    epoch_losses: list[float] = field(default_factory=list)
    seconds: float = 0.0


def _check_positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name}: expected an int >= 1, got {value!r}")
    return int(value)


def train_mono_depth(
    train_root: str | os.PathLike | torch.utils.data.Dataset,
    *,
    out_dir: str | os.PathLike | None,
    epochs: int = 10,
    lr: float = 1e-4,
    batch_size: int = 4,
    seed: int = 0,
    config: MonoDepthConfig | None = None,
    lam: float = SILOG_LAMBDA,
    l1_weight: float = 0.0,
    weight_decay: float = 0.0,
    max_steps: int | None = None,
    device: str | torch.device = "cpu",
    num_workers: int = 0,
    layout: str | None = None,
    object_split: str | None = None,
    style_split: str | None = None,
) -> MonoDepthTrainResult:
    """Train a :class:`MonoDepthNet` on the ground-truth depth of generated scenes.

    Adam (``lr``, ``weight_decay``) on :func:`mono_depth_loss` (SI-log, ``lam``, optional L1),
    shuffled mini-batches of ``batch_size`` (the last, smaller one kept), ``epochs`` passes or
    ``max_steps`` steps, whichever comes first. Deterministic for a ``seed`` on one device
    (``torch.manual_seed(seed)`` for the initialisation, a seeded generator for the shuffling).

    Args:
        train_root: a dataset root (read with :class:`MonoDepthDataset` and the split filters) or
            any dataset yielding ``{"image" (3,H,W), "depth" (1,H,W)}``.
        out_dir: folder to save to (:func:`save_mono_depth`), or ``None`` to not save.
        epochs, lr, batch_size, seed, config, lam, l1_weight, weight_decay, max_steps, device,
        num_workers: as described above.
        layout, object_split, style_split: filters when ``train_root`` is a path.

    Returns:
        :class:`MonoDepthTrainResult` (model in eval mode).
    """
    epochs = _check_positive_int(epochs, "epochs")
    batch_size = _check_positive_int(batch_size, "batch_size")
    if max_steps is not None:
        max_steps = _check_positive_int(max_steps, "max_steps")
    if not (isinstance(lr, (int, float)) and math.isfinite(lr) and lr > 0):
        raise ConfigError(f"lr: expected a finite number > 0, got {lr!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ConfigError(f"seed: expected an int, got {seed!r}")
    if isinstance(train_root, torch.utils.data.Dataset):
        dataset = train_root
    else:
        dataset = MonoDepthDataset(train_root, layout=layout, object_split=object_split, style_split=style_split)
    torch.manual_seed(int(seed))
    model = MonoDepthNet(config).to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=weight_decay)
    generator = torch.Generator().manual_seed(int(seed))
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=batch_size, shuffle=True, generator=generator, num_workers=num_workers, drop_last=False
    )
    losses: list[float] = []
    epoch_losses: list[float] = []
    t0 = time.perf_counter()
    model.train()
    done = False
    for _ in range(epochs):
        this_epoch = []
        for batch in loader:
            image = batch["image"].to(device)
            target = batch["depth"].to(device)
            loss = mono_depth_loss(model.forward_log(image), target, lam=lam, l1_weight=l1_weight)
            if not bool(torch.isfinite(loss.detach())):
                raise NonFiniteError(f"train_mono_depth: loss became {float(loss.detach())} at step {len(losses)}")
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            value = float(loss.detach())
            losses.append(value)
            this_epoch.append(value)
            if max_steps is not None and len(losses) >= max_steps:
                done = True
                break
        epoch_losses.append(float(np.mean(this_epoch)) if this_epoch else float("nan"))
        if done:
            break
    seconds = time.perf_counter() - t0
    model.eval()
    saved = None
    if out_dir is not None:
        training = {
            "train_root": str(train_root) if not isinstance(train_root, torch.utils.data.Dataset) else None,
            "epochs": epochs,
            "lr": lr,
            "batch_size": batch_size,
            "seed": int(seed),
            "lam": lam,
            "l1_weight": l1_weight,
            "weight_decay": weight_decay,
            "max_steps": max_steps,
            "steps": len(losses),
            "n_items": len(dataset),
            "losses": losses,
            "epoch_losses": epoch_losses,
            "seconds": seconds,
        }
        saved = save_mono_depth(model, out_dir, training=training)
    return MonoDepthTrainResult(model=model, out_dir=saved, losses=losses, epoch_losses=epoch_losses, seconds=seconds)


def save_mono_depth(
    model: MonoDepthNet, out_dir: str | os.PathLike, *, training: Mapping[str, Any] | None = None
) -> Path:
    """Write ``model.safetensors`` (state dict, contiguous CPU tensors) and ``config.json``
    (``{"format": "graspkit-mono-depth", "version": 1, "config": ..., "training": ...}``)."""
    from safetensors.torch import save_file

    if not isinstance(model, MonoDepthNet):
        raise MonoDepthError(f"model: expected a MonoDepthNet, got {type(model).__name__}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_file(state, str(out / WEIGHTS_FILE))
    meta = {
        "format": "graspkit-mono-depth",
        "version": 1,
        "config": model.config.model_dump(mode="json"),
        "training": dict(training or {}),
    }
    (out / CONFIG_FILE).write_text(json.dumps(meta, indent=2))
    return out


def load_mono_depth(model_dir: str | os.PathLike, *, device: str | torch.device = "cpu") -> MonoDepthNet:
    """Rebuild a :class:`MonoDepthNet` saved by :func:`save_mono_depth` (eval mode).

    Raises:
        MonoDepthError: missing files, a foreign ``config.json``, or weights that do not match.
    """
    from safetensors.torch import load_file

    path = Path(model_dir)
    cfg_path, w_path = path / CONFIG_FILE, path / WEIGHTS_FILE
    for p in (cfg_path, w_path):
        if not p.is_file():
            raise MonoDepthError(f"{p}: missing (not a saved mono-depth model folder)")
    try:
        meta = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as exc:
        raise MonoDepthError(f"{cfg_path}: invalid JSON ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != "graspkit-mono-depth" or meta.get("version") != 1:
        raise MonoDepthError(f"{cfg_path}: not a graspkit-mono-depth version 1 config")
    try:
        config = MonoDepthConfig.model_validate(meta["config"])
    except Exception as exc:
        raise MonoDepthError(f"{cfg_path}: invalid config ({exc})") from exc
    model = MonoDepthNet(config)
    try:
        model.load_state_dict(load_file(str(w_path)), strict=True)
    except RuntimeError as exc:
        raise MonoDepthError(f"{w_path}: weights do not match the config ({exc})") from exc
    return model.to(device).eval()


def predict_depth(model: MonoDepthNet, image: Any) -> np.ndarray:
    """Metric depth of one image or a batch, in eval mode without autograd.

    Args:
        model: a :class:`MonoDepthNet`.
        image: ``(3, H, W)`` or ``(B, 3, H, W)`` float in ``[0, 1]`` (torch or numpy; the
            dataset's ``image``), or ``(H, W, 3)`` uint8 (a loaded RGB image).

    Returns:
        ``(H, W)`` or ``(B, H, W)`` float32 numpy depth, camera ``z`` in metres.

    Raises:
        ShapeError: another layout. NonFiniteError: NaN / inf pixels. FieldError: a non-model.
    """
    if not isinstance(model, MonoDepthNet):
        raise FieldError(f"model: expected a MonoDepthNet, got {type(model).__name__}")
    x = image
    if isinstance(x, np.ndarray):
        if x.dtype == np.uint8:
            if x.ndim != 3 or x.shape[-1] != 3:
                raise ShapeError(f"image: a uint8 image must be (H, W, 3), got {x.shape}")
            x = x.transpose(2, 0, 1).astype(np.float32) / 255.0
        x = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
    if not isinstance(x, Tensor):
        raise FieldError(f"image: expected a torch.Tensor or numpy array, got {type(x).__name__}")
    single = x.ndim == 3
    if single:
        x = x[None]
    if x.ndim != 4 or x.shape[1] != 3:
        raise ShapeError(f"image: expected (3, H, W), (B, 3, H, W) or uint8 (H, W, 3), got {tuple(image.shape)}")
    if not bool(torch.isfinite(x).all()):
        raise NonFiniteError("image: contains NaN or inf")
    param = next(model.parameters())
    with eval_mode(model), torch.no_grad():
        depth = model(x.to(device=param.device, dtype=param.dtype))[:, 0]
    out = depth.float().cpu().numpy()
    return out[0] if single else out

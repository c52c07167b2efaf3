"""Photometric augmentation of training images (the geometry -- pixels, intrinsics, pose -- is untouched).

Each image of a batch gets its own random factors, drawn from the stage's seeded generator, so a
run stays reproducible and resumable. With ``f ~ U[1 - a, 1 + a]`` per image:

* brightness ``a = brightness``: ``x <- f x``;
* contrast ``a = contrast``: ``x <- m + f (x - m)``, ``m`` the image's mean grey level;
* saturation ``a = saturation``: ``x <- g + f (x - g)``, ``g`` the pixel's grey level
  (ITU-R BT.601 luma weights);
* noise: ``x <- x + N(0, noise_std^2)`` per pixel and channel;

applied in that order, then clipped to ``[0, 1]``. All-zero settings leave the image unchanged
(the default). Glass and metal are photometric effects, so the geometry a network must infer
does not change with them; only the rendering's appearance does.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import Tensor

__all__ = ["AugmentConfig", "augment_images"]

LUMA = (0.299, 0.587, 0.114)


class AugmentConfig(BaseModel):
    """Photometric augmentation strengths (see the module docstring); 0 disables each."""

    model_config = ConfigDict(extra="forbid")
    brightness: float = Field(0.0, ge=0.0, lt=1.0)
    contrast: float = Field(0.0, ge=0.0, lt=1.0)
    saturation: float = Field(0.0, ge=0.0, lt=1.0)
    noise_std: float = Field(0.0, ge=0.0, le=0.5)

    @property
    def enabled(self) -> bool:
        return any(v > 0 for v in (self.brightness, self.contrast, self.saturation, self.noise_std))


def _factors(n: int, a: float, generator: torch.Generator) -> Tensor:
    return 1.0 + (torch.rand(n, generator=generator, dtype=torch.float64) * 2.0 - 1.0) * a


def augment_images(image: Tensor, cfg: AugmentConfig, generator: torch.Generator) -> Tensor:
    """``image (B, 3, H, W)`` in ``[0, 1]`` -> an augmented copy (the input is not modified)."""
    if not cfg.enabled:
        return image
    B = image.shape[0]
    shape = (B, 1, 1, 1)
    x = image
    if cfg.brightness > 0:
        x = x * _factors(B, cfg.brightness, generator).to(x).reshape(shape)
    if cfg.contrast > 0:
        m = x.mean(dim=(1, 2, 3), keepdim=True)
        x = m + _factors(B, cfg.contrast, generator).to(x).reshape(shape) * (x - m)
    if cfg.saturation > 0:
        w = torch.tensor(LUMA, dtype=x.dtype, device=x.device).reshape(1, 3, 1, 1)
        g = (x * w).sum(dim=1, keepdim=True)
        x = g + _factors(B, cfg.saturation, generator).to(x).reshape(shape) * (x - g)
    if cfg.noise_std > 0:
        noise = torch.randn(x.shape, generator=generator, dtype=torch.float32).to(x)
        x = x + cfg.noise_std * noise
    return x.clamp(0.0, 1.0)


def augment_batch(batch: Mapping[str, Any], cfg: AugmentConfig, generator: torch.Generator) -> dict[str, Any]:
    """``batch`` with its ``"image"`` augmented (a new dict; other entries shared)."""
    out = dict(batch)
    if cfg.enabled:
        out["image"] = augment_images(batch["image"], cfg, generator)
    return out

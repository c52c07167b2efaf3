"""Small building blocks shared by graspkit's networks."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
import torch.nn.functional as F
from torch import nn


def conv_bn_act(c_in: int, c_out: int) -> nn.Sequential:
    """``3 x 3`` convolution (padding 1, no bias) -> BatchNorm -> LeakyReLU(0.1):
    ``(B, c_in, H, W) -> (B, c_out, H, W)``; the decoder block of the normal and depth networks."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.LeakyReLU(0.1, inplace=True)
    )


def halve_resolution(x: torch.Tensor) -> torch.Tensor:
    """Half resolution with output sample ``k`` centred on input pixel ``2k`` (so the cell
    convention "cell ``j`` of stride ``s`` sits on pixel ``j s``" carries over, with twice the
    stride): a ``[1, 2, 1] / 4`` tent filter on each axis (replicated border), then every other
    pixel. ``(B, C, H, W) -> (B, C, ceil(H / 2), ceil(W / 2))``."""
    c = x.shape[1]
    k = torch.tensor([0.25, 0.5, 0.25], dtype=x.dtype, device=x.device)
    k2 = (k[:, None] * k[None, :]).expand(c, 1, 3, 3).contiguous()
    return F.conv2d(F.pad(x, (1, 1, 1, 1), mode="replicate"), k2, groups=c)[..., ::2, ::2]


@contextmanager
def eval_mode(module: nn.Module) -> Iterator[nn.Module]:
    """``with eval_mode(m):`` runs the block with ``m`` and every submodule in eval mode, then gives
    each module back its own ``training`` flag (also when the block raises).

    Modules already in eval mode are not touched: where none of them is training (inference, the
    usual case) it costs one walk over the modules instead of two recursive ``train()`` calls that
    set an attribute on each (about 1.7 ms a call over the bundled pipeline's 522 modules). A mix of
    modes (e.g. a frozen submodule in eval mode inside a training model) comes back as it was, not
    as the parent's flag. Flags are restored by assignment, so a ``train()`` override is not called
    on the way back (graspkit's modules have none).

    Yields:
        ``module`` itself.
    """
    training = [m for m in module.modules() if m.training]
    if training:
        module.eval()
    try:
        yield module
    finally:
        for m in training:
            m.training = True


__all__ = ["conv_bn_act", "eval_mode", "halve_resolution"]

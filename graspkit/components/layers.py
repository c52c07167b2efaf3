"""Small building blocks shared by graspkit's networks."""

from __future__ import annotations

from torch import nn


def conv_bn_act(c_in: int, c_out: int) -> nn.Sequential:
    """``3 x 3`` convolution (padding 1, no bias) -> BatchNorm -> LeakyReLU(0.1):
    ``(B, c_in, H, W) -> (B, c_out, H, W)``; the decoder block of the normal and depth networks."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.LeakyReLU(0.1, inplace=True)
    )


__all__ = ["conv_bn_act"]

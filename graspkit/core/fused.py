"""Fused, cache-blocked evaluation of the codecs' per-grasp arithmetic.

A codec writes its per-grasp arithmetic once, as a *kernel* ``kernel(ops, c, *columns)`` over
per-component 1-D arrays (``x0, x1, x2`` rather than an ``(N, 3)`` array) with plain arithmetic
and the few functions of :class:`Ops`; ``c`` holds the per-call constants (camera, platform
normal, gripper), read as ``c[i]``: Python floats in eager evaluation, a 1-D tensor in compiled
code (so a new camera pose is new data, not a recompilation). :func:`evaluate` then runs that
one kernel in one of three ways:

* **blocked** (numpy; torch without autograd): on consecutive row blocks of :data:`BLOCK`
  grasps, each result written straight into preallocated outputs. Every temporary is a block
  of a few tens of KB that stays in the CPU cache, so the arithmetic costs ufunc calls instead
  of memory traffic, and each output byte is written once.
* **whole** (torch with autograd, or on a GPU): on the full columns, the results stacked into
  new tensors, so the graph is the plain differentiable expression.
* **compiled** (torch, ``compile=True``): the *whole* form through ``torch.compile`` (inductor),
  which fuses the kernel into one loop (C++/OpenMP on CPU, Triton on GPU). The first call per
  process compiles (tens of seconds); shapes are dynamic, so later batch sizes reuse it.

All three evaluate the same expressions in the same order, so blocked and whole results are
identical (IEEE ``+ - * / sqrt`` are exactly rounded; the transcendental functions are the
backend's own); compiled code may contract multiply-adds (differences of a few ulp).

An output is described by :class:`Out`: its per-grasp shape, which kernel result fills which
entry, and constant entries (the ``[0, 0, 0, 1]`` bottom row of a pose).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspkit.core.arrays import Array, is_torch

BLOCK = 4096
"""Rows per block of the blocked evaluation on numpy: ~40 live float64 temporaries of 32 KB stay
in a 1-2 MB L2 cache while one ufunc call still covers thousands of elements
(``benchmarks/codec_throughput.py --block`` measures other values)."""
TORCH_BLOCK = 16384
"""Rows per block on torch CPU without autograd (a torch op costs a few microseconds more than a
numpy ufunc call, so larger blocks pay)."""


class Ops:
    """The functions a kernel may call besides arithmetic, for one backend (numpy or torch)."""

    def __init__(self, torch_backend: bool) -> None:
        self.torch = torch_backend
        if torch_backend:
            import torch

            self.sqrt, self.cos, self.sin, self.atan2 = torch.sqrt, torch.cos, torch.sin, torch.atan2
            self.where = torch.where
            self._clamp = torch.clamp
        else:
            self.sqrt, self.cos, self.sin, self.atan2 = np.sqrt, np.cos, np.sin, np.arctan2
            self.where = np.where

    def clip(self, x: Array, lo: float | None, hi: float | None) -> Array:
        """``x`` clipped to ``[lo, hi]`` (``None``: unbounded); NaN stays NaN."""
        if self.torch:
            return self._clamp(x, lo, hi)
        # np.minimum/np.maximum: a fraction of np.clip's per-call overhead
        if lo is not None:
            x = np.maximum(x, lo)
        if hi is not None:
            x = np.minimum(x, hi)
        return x


NUMPY_OPS = Ops(False)
_TORCH_OPS: Ops | None = None


def ops_for(x: Array) -> Ops:
    """The :class:`Ops` of ``x``'s backend."""
    global _TORCH_OPS
    if is_torch(x):
        if _TORCH_OPS is None:
            _TORCH_OPS = Ops(True)
        return _TORCH_OPS
    return NUMPY_OPS


@dataclass(frozen=True)
class Out:
    """One output array of a kernel.

    Attributes:
        shape: per-grasp shape, e.g. ``(4, 4)`` for poses, ``()`` for a scalar.
        entries: for each kernel result routed here, in order, its index within the grasp's
            item (``()`` for a scalar output), e.g. ``(0, 0), (1, 0), (2, 0)`` for a pose's
            first column.
        constants: ``(index, value)`` entries that are the same for every grasp.
    """

    shape: tuple[int, ...]
    entries: tuple[tuple[int, ...], ...]
    constants: tuple[tuple[tuple[int, ...], float], ...] = ()

    @property
    def width(self) -> int:
        return len(self.entries)


POSE_ENTRIES = tuple((r, c) for c in range(4) for r in range(3))
"""A pose's entries in the order ``x0 x1 x2 y0 y1 y2 z0 z1 z2 t0 t1 t2`` (rotation columns, then
the translation)."""
POSE = Out((4, 4), POSE_ENTRIES, tuple(((3, c), 1.0 if c == 3 else 0.0) for c in range(4)))
"""A ``(4, 4)`` rigid transform from 12 kernel results (see :data:`POSE_ENTRIES`)."""
CONTACTS = Out((2, 3), tuple((k, i) for k in range(2) for i in range(3)))
"""``(2, 3)`` contacts ``[P1, P2]`` from 6 kernel results ``P1_0 P1_1 P1_2 P2_0 P2_1 P2_2``."""
SCALAR = Out((), ((),))
"""An ``(N,)`` output from one kernel result."""


def vector(n: int) -> Out:
    """An ``(N, n)`` output from ``n`` kernel results."""
    return Out((n,), tuple((i,) for i in range(n)))


def columns(a: Array) -> tuple[Array, ...]:
    """The per-component 1-D views of an ``(N,)`` or ``(N, k)`` array (no copies)."""
    if len(a.shape) == 1:
        return (a,)
    return tuple(a[:, i] for i in range(a.shape[1]))


Kernel = Callable[..., Sequence[Array]]


def evaluate(
    kernel: Kernel,
    consts: Sequence[float],
    inputs: Sequence[Array],
    outs: Sequence[Out],
    *,
    compiled: Callable[..., Sequence[Array]] | None = None,
    block: int | None = None,
) -> list[Array]:
    """Run ``kernel(ops, consts, *inputs)`` over all grasps and return its outputs as arrays.

    Args:
        kernel: ``kernel(ops, c, *columns) -> results``; ``results`` are 1-D arrays, routed in
            order to ``outs`` (``outs[0].width`` results to the first output, and so on).
        consts: the kernel's constants ``c`` (Python floats).
        inputs: 1-D ``(N,)`` columns (views are fine), one backend, dtype and device.
        outs: the outputs (see :class:`Out`).
        compiled: for torch inputs, a ``torch.compile``-d :func:`whole` of this kernel (from
            :func:`compiled_whole`) to use instead of the eager evaluation.
        block: rows per block of the blocked evaluation (default :data:`BLOCK` for numpy,
            :data:`TORCH_BLOCK` for torch).
    Returns:
        One ``(N, *out.shape)`` array per output, fresh, in the inputs' backend and dtype.
    """
    first = inputs[0]
    if is_torch(first):
        import torch

        if compiled is not None:
            c = torch.tensor([float(v) for v in consts], dtype=first.dtype, device=first.device)
            return list(compiled(c, *inputs))
        grad = torch.is_grad_enabled() and any(x.requires_grad for x in inputs)
        if grad or first.device.type != "cpu":
            return whole(kernel, outs, consts, *inputs)
        return _blocked(kernel, consts, inputs, outs, block or TORCH_BLOCK)
    return _blocked(kernel, consts, inputs, outs, block or BLOCK)


def whole(kernel: Kernel, outs: Sequence[Out], consts: Any, *inputs: Array) -> list[Array]:
    """The kernel on the full columns, results stacked into new arrays (differentiable)."""
    return _whole(kernel, _plan(outs), ops_for(inputs[0]), consts, inputs)


def _plan(outs: Sequence[Out]) -> list[tuple[tuple[int, ...], list[int | float]]]:
    """Per output: its per-grasp shape and, per flat entry, the kernel result (int) or constant (float)."""
    plan = []
    pos = 0
    for out in outs:
        flat: list[int | float] = [0.0] * math.prod(out.shape)
        for idx in out.entries:
            flat[int(np.ravel_multi_index(idx, out.shape)) if idx else 0] = pos
            pos += 1
        for idx, value in out.constants:
            flat[int(np.ravel_multi_index(idx, out.shape))] = float(value)
        plan.append((out.shape, flat))
    return plan


def _whole(kernel: Kernel, plan, ops: Ops, consts: Any, inputs: Sequence[Array]) -> list[Array]:
    results = kernel(ops, consts, *inputs)
    first = inputs[0]
    n = first.shape[0]
    xp = _torch() if ops.torch else np
    arrays = []
    for shape, flat in plan:
        if shape == ():
            arrays.append(results[flat[0]])
            continue
        pieces = [results[k] if isinstance(k, int) else xp.full_like(first, k) for k in flat]
        arrays.append(xp.reshape(xp.stack(pieces, -1), (n, *shape)))
    return arrays


def compiled_whole(kernel: Kernel, outs: Sequence[Out]) -> Callable[..., Sequence[Array]]:
    """``torch.compile`` (inductor, dynamic shapes) of :func:`whole` for this kernel; call it as
    ``fn(c, *inputs)`` with ``c`` a 1-D tensor of the constants (as :func:`evaluate` does)."""
    torch = _torch()
    plan = _plan(outs)
    ops = ops_for(torch.zeros(()))

    def fn(consts, *inputs):
        return _whole(kernel, plan, ops, consts, inputs)

    return torch.compile(fn, dynamic=True)


def _torch() -> Any:
    import torch

    return torch


def _blocked(
    kernel: Kernel, consts: Sequence[float], inputs: Sequence[Array], outs: Sequence[Out], block: int
) -> list[Array]:
    first = inputs[0]
    ops = ops_for(first)
    n = int(first.shape[0])
    arrays = [_empty(first, (n, *o.shape)) for o in outs]
    targets = []  # (array, item index, kernel result position)
    pos = 0
    for arr, out in zip(arrays, outs, strict=True):
        for idx in out.entries:
            targets.append((arr, idx, pos))
            pos += 1
    with np.errstate(divide="ignore", invalid="ignore"):  # guarded by the codec's checks
        for a in range(0, n, block):
            b = min(a + block, n)
            rows = slice(a, b)
            results = kernel(ops, consts, *(x[rows] for x in inputs))
            for arr, idx, k in targets:
                arr[(rows, *idx)] = results[k]
            for arr, out in zip(arrays, outs, strict=True):
                for idx, value in out.constants:
                    arr[(rows, *idx)] = value
    return arrays


def _empty(like: Array, shape: tuple[int, ...]) -> Array:
    if is_torch(like):
        import torch

        return torch.empty(shape, dtype=like.dtype, device=like.device)
    return np.empty(shape, dtype=like.dtype)

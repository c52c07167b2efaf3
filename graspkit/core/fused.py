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
* **numba** (numpy float64, numba installed: the ``fast`` extra): the kernel compiled by numba
  on one grasp's scalars inside one loop over the grasps that stores every result straight into
  the outputs (:mod:`graspkit.core.numba_kernels`); chosen by :func:`kernel_backend`
  (automatic from :data:`NUMBA_MIN_ROWS` grasps, by default); validated decoders fuse their
  checks into the same loop (:func:`evaluate_checked`).
* **compiled** (torch, ``compile=True``): the *whole* form through ``torch.compile`` (inductor),
  which fuses the kernel into one loop (C++/OpenMP on CPU, Triton on GPU); on a CPU without
  autograd, on blocks of :data:`COMPILED_BLOCK` rows whose outputs the loop writes in place
  (:class:`CompiledKernel`). The first call per process compiles (tens of seconds); shapes are
  dynamic, so later batch sizes reuse it.

All of them evaluate the same expressions in the same order, so blocked, whole and numba results
are identical (IEEE ``+ - * / sqrt`` are exactly rounded, and numba runs with ``fastmath=False``:
no contraction; the transcendental functions are the backend's own, numba's being libm's: an ulp
apart at most); torch-compiled code may contract multiply-adds (differences of a few ulp).

An output is described by :class:`Out`: its per-grasp shape, which kernel result fills which
entry, and constant entries (the ``[0, 0, 0, 1]`` bottom row of a pose).

Outputs and memory: each output byte is written once, into a caller's buffer (``out=``, checked
by :func:`check_out`) or into a fresh array. Fresh memory costs page faults, and these dominate
a decode on a virtual machine (``benchmarks/codec_throughput.py``: filling a fresh 128 B/grasp
array costs 3x filling a reused one), so callers that decode batch after batch pass ``out=``.
A fresh torch CPU output is allocated by numpy and shared (``torch.from_numpy``): numpy asks
the kernel for transparent huge pages on large arrays (``madvise``), which makes the faults
about 4x cheaper than ``torch.empty``'s 4 KB ones on these machines; such a tensor is an
ordinary CPU tensor except that its storage cannot be resized in place (``resize_``).
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from graspkit.core.arrays import Array, is_torch
from graspkit.core.errors import InputTypeError, MissingDependencyError, ShapeError

BLOCK = 8192
"""Rows per block of the blocked evaluation on numpy: the live float64 temporaries of 64 KB stay
in the 1-2 MB L2 plus the shared L3 while one ufunc call covers enough elements that its fixed
cost (about a microsecond) is small (``benchmarks/codec_throughput.py --block`` measures other
values; 8192 beat 4096 by 10-20 % on the 2-core AMD EPYC VM)."""
TORCH_BLOCK = 16384
"""Rows per block on torch CPU without autograd (a torch op costs a few microseconds more than a
numpy ufunc call, so larger blocks pay)."""
COMPILED_BLOCK = 65536
"""Rows per call of a compiled kernel on CPU without autograd: the compiled loop writes each
block's outputs in place, so they are stored while the block's inputs are still in cache (one
whole-array call was 2x slower: the constant entries of a pose become extra passes over the
whole output)."""
NUMBA_MIN_ROWS = 2048
"""Batches from this many grasps use numba under the ``"auto"`` backend: smaller ones (most
calls in tests and pipelines) never trigger a compilation, larger ones amortise it (a second per
kernel and input layout, once per machine: the compiled loops are cached on disk)."""

KERNEL_BACKENDS = ("auto", "numpy", "numba")
_DEFAULT_KERNEL_BACKEND = os.environ.get("GRASPKIT_KERNELS", "auto")
_KERNEL_BACKEND: contextvars.ContextVar[str] = contextvars.ContextVar(
    "graspkit_kernel_backend", default=_DEFAULT_KERNEL_BACKEND
)
_NUMBA_FAILED: set = set()


@contextlib.contextmanager
def kernel_backend(name: str) -> Iterator[None]:
    """Choose how numpy inputs are evaluated inside the ``with`` block (this thread/context).

    Args:
        name: ``"auto"`` (default; also ``$GRASPKIT_KERNELS``): numba for float64 batches of at
            least :data:`NUMBA_MIN_ROWS` grasps when numba imports, else the blocked numpy form;
            ``"numpy"``: always the blocked numpy form; ``"numba"``: numba for every float64
            batch (other dtypes, and torch, are unaffected).
    Raises:
        ValueError: an unknown name.
        MissingDependencyError: ``"numba"`` without numba installed.
    """
    if name not in KERNEL_BACKENDS:
        raise ValueError(f"fused.kernel_backend: expected one of {KERNEL_BACKENDS}, got {name!r}")
    if name == "numba":
        from graspkit.core import numba_kernels

        if not numba_kernels.available():
            raise MissingDependencyError("fused.kernel_backend('numba') needs numba: pip install 'graspkit[fast]'")
    token = _KERNEL_BACKEND.set(name)
    try:
        yield
    finally:
        _KERNEL_BACKEND.reset(token)


class Ops:
    """The functions a kernel may call besides arithmetic, for one backend (numpy or torch).

    ``cos`` and ``sin`` take angles in radians with ``|x| <= 2^19 pi/2`` (8.2e5): the numba loops
    (:mod:`graspkit.core.numba_kernels`) compute them without libm inside that range and give NaN
    outside it; the codecs' kernels clip their angles to ``[0, pi]`` first."""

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
    compiled: CompiledKernel | None = None,
    block: int | None = None,
    out: Sequence[Array | None] | None = None,
) -> list[Array]:
    """Run ``kernel(ops, consts, *inputs)`` over all grasps and return its outputs as arrays.

    Args:
        kernel: ``kernel(ops, c, *columns) -> results``; ``results`` are 1-D arrays, routed in
            order to ``outs`` (``outs[0].width`` results to the first output, and so on).
        consts: the kernel's constants ``c`` (Python floats).
        inputs: 1-D ``(N,)`` columns (views are fine), one backend, dtype and device.
        outs: the outputs (see :class:`Out`).
        compiled: for torch inputs, the :class:`CompiledKernel` of this kernel (from
            :func:`compiled_whole`) to use instead of the eager evaluation: its whole form under
            autograd or on a GPU, else :meth:`CompiledKernel.into` on blocks of
            :data:`COMPILED_BLOCK` rows.
        block: rows per block of the blocked evaluation (default :data:`BLOCK` for numpy,
            :data:`TORCH_BLOCK` for torch).
        out: per output, a caller's buffer to write it into (``None``: a fresh array), already
            checked with :func:`check_out`; it must not overlap the inputs.
    Returns:
        One ``(N, *out.shape)`` array per output in the inputs' backend and dtype: the caller's
        buffer where one was given, else fresh.
    """
    first = inputs[0]
    n = int(first.shape[0])
    buffers = list(out) if out is not None else [None] * len(outs)
    if is_torch(first):
        import torch

        grad = torch.is_grad_enabled() and any(x.requires_grad for x in inputs)
        if grad or first.device.type != "cpu":
            if compiled is not None:
                c = torch.tensor([float(v) for v in consts], dtype=first.dtype, device=first.device)
                results = list(compiled(c, *inputs))
            else:
                results = whole(kernel, outs, consts, *inputs)
            return [r if b is None else b.copy_(r) for r, b in zip(results, buffers, strict=True)]
        arrays = [b if b is not None else _empty(first, (n, *o.shape)) for b, o in zip(buffers, outs, strict=True)]
        if compiled is not None:
            c = torch.tensor([float(v) for v in consts], dtype=first.dtype)
            for rows in _row_blocks(n, block or COMPILED_BLOCK):
                compiled.into(c, [a[rows] for a in arrays], [x[rows] for x in inputs])
            return arrays
        return _blocked(kernel, consts, inputs, outs, block or TORCH_BLOCK, arrays)
    arrays = [b if b is not None else _empty(first, (n, *o.shape)) for b, o in zip(buffers, outs, strict=True)]
    if block is None and _numba_wanted(kernel, inputs, n):
        done = _numba(kernel, consts, inputs, outs, arrays)
        if done is not None:
            return done
    return _blocked(kernel, consts, inputs, outs, block or BLOCK, arrays)


def evaluate_checked(
    kernel: Kernel,
    consts: Sequence[float],
    inputs: Sequence[Array],
    outs: Sequence[Out],
    flags: Callable[..., bool],
    flag_consts: Sequence[float],
    *,
    out: Sequence[Array | None] | None = None,
) -> list[Array] | None:
    """:func:`evaluate` on numba with a codec's validation fused into the same loop, else ``None``.

    ``flags(o, k, x, r)`` (module level, numba-compilable like a kernel) tells, from one grasp's
    inputs ``x``, kernel results ``r`` (tuples; results beyond ``outs`` are computed for it and not
    stored) and constants ``k = flag_consts``, whether the codec's checks *may* refuse the grasp;
    it must be conservative (``True`` for anything a check raises on, NaN included). A validated
    decoder calls this first and, on ``None``, runs its own checked evaluation, which then
    raises the typed error (or, for a grasp flagged conservatively, returns the same result):
    every error keeps the one message of the numpy path.

    Returns:
        The outputs (as :func:`evaluate`) when the numba backend applies (:func:`kernel_backend`)
        and no grasp is flagged; ``None`` otherwise (torch, float32, numba absent or not chosen,
        a flagged grasp).
    """
    first = inputs[0]
    n = int(first.shape[0])
    if is_torch(first) or not _numba_wanted(kernel, inputs, n):
        return None
    from graspkit.core import numba_kernels

    buffers = list(out) if out is not None else [None] * len(outs)
    arrays = [b if b is not None else _empty(first, (n, *o.shape)) for b, o in zip(buffers, outs, strict=True)]
    c, k = tuple(float(v) for v in consts), tuple(float(v) for v in flag_consts)
    try:
        loop = numba_kernels.driver(kernel, len(inputs), _plan(outs), flags)
        bad = loop(c, k, *inputs, *arrays)
    except Exception as exc:  # see _numba
        if _KERNEL_BACKEND.get() == "numba" or not _is_numba_error(exc):
            raise
        _NUMBA_FAILED.add(kernel)
        warnings.warn(f"fused: numba cannot compile {kernel.__qualname__} ({exc}); using numpy", stacklevel=2)
        return None
    return None if bad else arrays


def _numba_wanted(kernel: Kernel, inputs: Sequence[Array], n: int) -> bool:
    backend = _KERNEL_BACKEND.get()
    if backend == "numpy" or kernel in _NUMBA_FAILED or any(x.dtype != np.float64 for x in inputs):
        return False
    if backend == "auto" and n < NUMBA_MIN_ROWS:
        return False
    from graspkit.core import numba_kernels

    return numba_kernels.available()


def _numba(kernel: Kernel, consts: Sequence[float], inputs: Sequence[Array], outs: Sequence[Out], arrays) -> Any:
    """The numba evaluation into ``arrays``; ``None`` where the kernel does not compile under the
    ``"auto"`` backend (warned once, then numpy for that kernel)."""
    from graspkit.core import numba_kernels

    c = tuple(float(v) for v in consts)
    try:
        loop = numba_kernels.driver(kernel, len(inputs), _plan(outs))
        loop(c, *inputs, *arrays)
    except Exception as exc:  # a kernel numba cannot compile: not an input error
        if _KERNEL_BACKEND.get() == "numba" or not _is_numba_error(exc):
            raise
        _NUMBA_FAILED.add(kernel)
        warnings.warn(f"fused: numba cannot compile {kernel.__qualname__} ({exc}); using numpy", stacklevel=3)
        return None
    return arrays


def _is_numba_error(exc: Exception) -> bool:
    """A failure of compiling (a construct numba rejects, a kernel that is not module-level) or of
    writing the loop's file (a read-only cache directory)."""
    import numba

    return isinstance(exc, numba.core.errors.NumbaError | ValueError | OSError)


def check_out(buffer: Any, shape: tuple[int, ...], like: Array, name: str) -> Array:
    """Require ``buffer`` to be a writable array for an output of ``shape`` in ``like``'s backend,
    dtype and device (the one-line check every ``out=`` argument goes through).

    Args:
        buffer: the caller's array.
        shape: the full expected shape, e.g. ``(N, 4, 4)``.
        like: an input of the operation (backend, dtype and device to match).
        name: the argument, for the message (``"monograsp.decode: out[0] (poses)"``).
    Returns:
        ``buffer``.
    Raises:
        InputTypeError: another backend, dtype or device, a read-only numpy array, or a torch
            tensor that requires grad.
        ShapeError: another shape.
    """
    if is_torch(like) != is_torch(buffer) or not hasattr(buffer, "shape"):
        want = "a torch tensor" if is_torch(like) else "a numpy array"
        raise InputTypeError(f"{name}: expected {want} like the inputs, got {type(buffer).__name__}")
    if tuple(buffer.shape) != tuple(shape):
        raise ShapeError(f"{name}: expected shape {tuple(shape)}, got {tuple(buffer.shape)}")
    if buffer.dtype != like.dtype:
        raise InputTypeError(f"{name}: expected dtype {like.dtype} (the inputs'), got {buffer.dtype}")
    if is_torch(like):
        if buffer.device != like.device:
            raise InputTypeError(f"{name}: expected device {like.device} (the inputs'), got {buffer.device}")
        if buffer.requires_grad:
            raise InputTypeError(f"{name}: an out= tensor must not require grad (it is written in place)")
    elif not buffer.flags.writeable:
        raise InputTypeError(f"{name}: the array is read-only")
    return buffer


def check_out_fields(out: Any, shapes: Mapping[str, tuple[int, ...]], like: Array, who: str) -> list:
    """:func:`check_out` for an encoder's ``out=``: a mapping with exactly the field names of
    ``shapes`` (``None``: none given). Returns the buffers in the order of ``shapes``."""
    if out is None:
        return [None] * len(shapes)
    if not isinstance(out, Mapping) or sorted(out) != sorted(shapes):
        got = sorted(out) if isinstance(out, Mapping) else type(out).__name__
        raise InputTypeError(f"{who}: out: expected a mapping with exactly the fields {list(shapes)}, got {got}")
    return [check_out(out[k], shape, like, f"{who}: out[{k!r}]") for k, shape in shapes.items()]


def check_outs(outs: Any, names: Sequence[str], shapes: Sequence[tuple[int, ...]], like: Array, who: str) -> list:
    """:func:`check_out` for a tuple of buffers ``outs`` (``None``: none given), one per name."""
    if outs is None:
        return [None] * len(names)
    if not isinstance(outs, tuple | list) or len(outs) != len(names):
        got = f"{len(outs)} items" if isinstance(outs, tuple | list) else type(outs).__name__
        raise InputTypeError(f"{who}: out: expected a tuple of {len(names)} arrays ({', '.join(names)}), got {got}")
    return [
        check_out(b, shape, like, f"{who}: out[{i}] ({nm})")
        for i, (b, nm, shape) in enumerate(zip(outs, names, shapes, strict=True))
    ]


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


class CompiledKernel:
    """``torch.compile`` (inductor, dynamic shapes) forms of one kernel, each compiled on first use.

    Calling it, ``fn(c, *inputs)`` (``c`` a 1-D tensor of the constants), is :func:`whole`
    compiled: fresh, differentiable outputs (autograd, GPU). :meth:`into` writes the outputs into
    given tensors instead (CPU without autograd, one block at a time, see :func:`evaluate`).
    """

    def __init__(self, kernel: Kernel, outs: Sequence[Out]) -> None:
        self.kernel, self.plan = kernel, _plan(outs)
        self._whole: Callable[..., Sequence[Array]] | None = None
        self._into: Callable[..., None] | None = None

    def __call__(self, consts: Any, *inputs: Array) -> Sequence[Array]:
        if self._whole is None:
            kernel, plan, ops = self.kernel, self.plan, ops_for(_torch().zeros(()))

            def fn(consts, *inputs):
                return _whole(kernel, plan, ops, consts, inputs)

            self._whole = _torch().compile(fn, dynamic=True)
        return self._whole(consts, *inputs)

    def into(self, consts: Any, arrays: Sequence[Array], inputs: Sequence[Array]) -> None:
        """Write the kernel's outputs on ``inputs`` into ``arrays`` (no autograd)."""
        if self._into is None:
            kernel, plan, ops = self.kernel, self.plan, ops_for(_torch().zeros(()))

            def fn(consts, arrays, inputs):
                for a, r in zip(arrays, _whole(kernel, plan, ops, consts, inputs), strict=True):
                    a.copy_(r)

            self._into = _torch().compile(fn, dynamic=True)
        with _torch().no_grad():
            self._into(consts, list(arrays), list(inputs))


def compiled_whole(kernel: Kernel, outs: Sequence[Out]) -> CompiledKernel:
    """The :class:`CompiledKernel` of ``kernel`` with outputs ``outs`` (compiled lazily; pass it to
    :func:`evaluate` as ``compiled=``)."""
    return CompiledKernel(kernel, outs)


def _torch() -> Any:
    import torch

    return torch


def _row_blocks(n: int, block: int):
    return (slice(a, min(a + block, n)) for a in range(0, n, block))


def _blocked(
    kernel: Kernel,
    consts: Sequence[float],
    inputs: Sequence[Array],
    outs: Sequence[Out],
    block: int,
    arrays: list[Array],
) -> list[Array]:
    first = inputs[0]
    ops = ops_for(first)
    n = int(first.shape[0])
    targets = []  # (array, item index, kernel result position)
    pos = 0
    for arr, out in zip(arrays, outs, strict=True):
        for idx in out.entries:
            targets.append((arr, idx, pos))
            pos += 1
    with np.errstate(divide="ignore", invalid="ignore"):  # guarded by the codec's checks
        for rows in _row_blocks(n, block):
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

        np_dtype = {torch.float64: np.float64, torch.float32: np.float32}.get(like.dtype)
        if like.device.type == "cpu" and np_dtype is not None:
            # numpy's allocation (transparent huge pages): see the module docstring
            return torch.from_numpy(np.empty(shape, dtype=np_dtype))
        return torch.empty(shape, dtype=like.dtype, device=like.device)
    return np.empty(shape, dtype=like.dtype)

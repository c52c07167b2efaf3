"""The codecs' fused kernels compiled with numba: one loop over grasps, no temporaries.

A kernel of :mod:`graspkit.core.fused` is plain arithmetic on its columns plus the few
functions of :class:`~graspkit.core.fused.Ops`, so the same Python function, called on one
grasp's scalars, is also a scalar kernel. :func:`driver` compiles it with numba (nopython,
``fastmath=False``: no reassociation and no multiply-add contraction, so ``+ - * / sqrt`` are
exactly the IEEE operations numpy performs, in the same order; ``error_model="numpy"``: a
division by zero is ``inf``/``NaN`` as in numpy, not an exception; ``cos, sin`` are fdlibm's
algorithm written out below (within 1 ulp of numpy's libm, tested), ``atan2`` libm's) and wraps
it in a generated loop over blocks of :data:`BLOCK` grasps: the block's inputs are gathered into
contiguous rows, the kernel runs over the block as a loop of independent lanes that LLVM
vectorizes (4 grasps an AVX2 instruction), and the results are scattered into the outputs'
entries, constants included (the ``[0, 0, 0, 1]`` row of a pose): each output byte is written
once; the only allocations are the two block scratches.

The loop is serial (``parallel=False``): the codecs' figure of merit is one core in one process
(``benchmarks/codec_throughput.py``); callers that want more cores split the batch.

Compiled code is cached on disk (``cache=True``). numba caches only functions whose source is a
file, so the generated loop is written to ``$GRASPKIT_NUMBA_CACHE`` (default
``~/.cache/graspkit/numba``) under a name that hashes the kernel's bytecode and constants (and
those of the helpers it calls), the output plan, this module and the numba version: an edited
kernel is a new file, never a stale cache entry. The first call of a kernel for an input layout
compiles (0.5-1 s); later processes load the cache (10 ms).

numba is optional (the ``fast`` extra); without it :func:`available` is ``False`` and
:mod:`graspkit.core.fused` evaluates on numpy.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import sys
import threading
import types
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

try:  # optional dependency
    import numba
    from numba import types as nbtypes
    from numba.core.imputils import lower_constant
    from numba.extending import models, overload_method, register_model, typeof_impl
except ImportError:  # pragma: no cover - exercised by the numba-free environments
    numba = None

__all__ = ["OPS", "available", "driver"]


def available() -> bool:
    """Whether numba imports (the ``fast`` extra is installed)."""
    return numba is not None


# --- cos and sin without a libm call -----------------------------------------------------------
# libm's cos and sin cost 15-20 ns a call here (AVX2; numpy's float64 cos is no faster), about a
# third of a monograsp or L2G decode in the numba loop. The functions below are the classic
# fdlibm algorithm (Sun Microsystems 1993, as kept in FreeBSD's msun: e_rem_pio2.c, k_sin.c,
# k_cos.c; the constants are theirs): Cody-Waite reduction by pi/2 with a three-part pi/2 (118
# bits), then the minimax polynomials on [-pi/4, pi/4] with the reduction's tail. Plain float
# arithmetic, so numba inlines them into the loop; error below 1 ulp (fdlibm's bound), tested
# against numpy's cos/sin in tests/core/test_numba_kernels.py. Outside |x| <= 2^19 pi/2 (8.2e5
# rad) they return NaN rather than call libm: LLVM hoists a libm call out of its branch (the
# intrinsic is speculatable) and pays for it on every grasp (measured: 3.4 ns a cos without the
# fallback, 19-21 ns with it, either way). The codecs' kernels clip their angles to [0, pi].

_INVPIO2 = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # second 33 bits
_PIO2_2T = 2.02226624879595063154e-21
_PIO2_3 = 2.02226624871116645580e-21  # third 33 bits
_PIO2_3T = 8.47842766036889956997e-32
_ROUND = 6755399441055744.0  # 1.5 * 2^52
_REDUCE_MAX = 8.2354966e05  # 2^19 pi/2: n * _PIO2_k stays exact
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11


def rem_pio2(x: float) -> tuple[int, float, float]:
    """``x = n pi/2 + (y0 + y1)`` with ``|y0 + y1| <= pi/4`` (about), ``y1`` the tail of ``y0``;
    for ``|x| <= 2^19 pi/2`` (fdlibm's medium case, with all three refinement steps)."""
    fn = (x * _INVPIO2 + _ROUND) - _ROUND  # nearest integer (ties to even), |x| < 2^51 pi/2
    fn = fn if fn == fn else 0.0  # NaN x: quadrant 0 (int(NaN) is undefined); y0 stays NaN
    r = x - fn * _PIO2_1  # exact: fn has at most 20 bits, _PIO2_1 33
    t = r
    w = fn * _PIO2_2
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)
    t = r
    w = fn * _PIO2_3
    r = t - w
    w = fn * _PIO2_3T - ((t - r) - w)
    y0 = r - w
    y1 = (r - y0) - w
    return int(fn), y0, y1


def kernel_sin(x: float, y: float) -> float:
    """sin(x + y) for ``|x + y| <= pi/4``, ``y`` the tail of ``x`` (fdlibm ``__kernel_sin``)."""
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * x
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


def kernel_cos(x: float, y: float) -> float:
    """cos(x + y) for ``|x + y| <= pi/4``, ``y`` the tail of ``x`` (fdlibm ``__kernel_cos``)."""
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


def _quadrant(x: float) -> tuple[int, float, float]:
    """``(n, sin r, cos r)`` with ``x = n pi/2 + r``, ``|r| <= pi/4``; NaN outside ``|x| <= 2^19 pi/2``."""
    n, y0, y1 = rem_pio2(x if abs(x) <= _REDUCE_MAX else math.nan)
    return n, kernel_sin(y0, y1), kernel_cos(y0, y1)


def fast_cos(x: float) -> float:
    """cos(x) in radians, error < 1 ulp, for ``|x| <= 2^19 pi/2``; NaN beyond (and for inf, NaN)."""
    n, s, c = _quadrant(x)
    # quadrant n mod 4: cos, -sin, -cos, sin; selects, not branches (n is data: no prediction)
    v = s if n & 1 else c
    return -v if (n + 1) & 2 else v


def fast_sin(x: float) -> float:
    """sin(x) in radians, error < 1 ulp, for ``|x| <= 2^19 pi/2``; NaN beyond (and for inf, NaN)."""
    n, s, c = _quadrant(x)
    v = c if n & 1 else s  # quadrant n mod 4: sin, cos, -sin, -cos
    return -v if n & 2 else v


class ScalarOps:
    """The :class:`~graspkit.core.fused.Ops` functions on one grasp's scalars, inside numba code.

    Only its type exists in compiled code (no data); each method is an ``overload_method`` below
    with the numpy semantics: ``clip`` is ``np.maximum`` then ``np.minimum`` (NaN stays NaN,
    ``None`` bound skipped), ``where(cond, a, b)`` is ``a if cond else b``."""


OPS = ScalarOps()
"""The instance kernels receive as ``o`` in compiled code."""

if numba is not None:

    class ScalarOpsType(nbtypes.Dummy):
        def __init__(self) -> None:
            super().__init__(name="graspkit.ScalarOps")

    scalar_ops_type = ScalarOpsType()

    @typeof_impl.register(ScalarOps)
    def _typeof_ops(val, c):
        return scalar_ops_type

    register_model(ScalarOpsType)(models.OpaqueModel)

    @lower_constant(ScalarOpsType)
    def _lower_ops(context, builder, ty, pyval):
        return context.get_dummy_value()

    def _method(name: str, impl: Callable) -> None:
        overload_method(ScalarOpsType, name, jit_options={"fastmath": False})(impl)

    _method("sqrt", lambda o, x: lambda o, x: math.sqrt(x))
    _TRIG: dict = {}

    def _compiled(fn: Callable) -> Callable:
        f = _jit_tree(fn, _TRIG)  # at typing time, when _jit_tree exists
        return lambda o, x: f(x)

    _method("cos", lambda o, x: _compiled(fast_cos))
    _method("sin", lambda o, x: _compiled(fast_sin))
    _method("atan2", lambda o, y, x: lambda o, y, x: math.atan2(y, x))
    _method("where", lambda o, cond, a, b: lambda o, cond, a, b: a if cond else b)

    def _is_none(t) -> bool:
        return t is None or isinstance(t, nbtypes.NoneType | nbtypes.Omitted)

    def _clip(o, x, lo, hi):
        # np.maximum(x, lo): NaN if x is NaN (lo is a finite constant); likewise np.minimum
        if _is_none(lo) and _is_none(hi):
            return lambda o, x, lo, hi: x
        if _is_none(hi):
            return lambda o, x, lo, hi: lo if x < lo else x
        if _is_none(lo):
            return lambda o, x, lo, hi: hi if x > hi else x

        def both(o, x, lo, hi):
            x = lo if x < lo else x
            return hi if x > hi else x

        return both

    _method("clip", _clip)


def cache_dir() -> Path:
    """Where the generated loops (and numba's cache of them, in ``__pycache__``) live."""
    root = os.environ.get("GRASPKIT_NUMBA_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "graspkit" / "numba"


def _helpers(fn: types.FunctionType) -> dict[str, types.FunctionType]:
    """The module-level Python functions ``fn`` calls (transitively), by name."""
    found: dict[str, types.FunctionType] = {}
    todo = [fn]
    while todo:
        f = todo.pop()
        for name in f.__code__.co_names:
            g = f.__globals__.get(name)
            if isinstance(g, types.FunctionType) and name not in found and g is not fn:
                found[name] = g
                todo.append(g)
    return found


def _code_digest(code: types.CodeType, h) -> None:
    h.update(code.co_code)
    h.update(repr(code.co_names).encode())
    h.update(repr(code.co_varnames).encode())
    for k in code.co_consts:
        if isinstance(k, types.CodeType):
            _code_digest(k, h)
        else:
            h.update(repr(k).encode())


def _jit_tree(fn: types.FunctionType, cache: dict) -> Any:
    """``fn`` compiled by numba, with the Python functions it calls compiled too (a copy of
    ``fn`` whose globals point at the compiled helpers; ``fn`` itself is untouched)."""
    if fn in cache:
        return cache[fn]
    glob = dict(fn.__globals__)
    for name in fn.__code__.co_names:
        g = fn.__globals__.get(name)
        if isinstance(g, types.FunctionType) and g is not fn:
            glob[name] = _jit_tree(g, cache)
    copy = types.FunctionType(fn.__code__, glob, fn.__name__, fn.__defaults__, fn.__closure__)
    cache[fn] = numba.njit(fastmath=False, error_model="numpy", inline="always")(copy)
    return cache[fn]


_LOOPS: dict[tuple, Any] = {}
_LOCK = threading.Lock()


def driver(
    kernel: Callable,
    n_inputs: int,
    plan: Sequence[tuple[tuple[int, ...], list[int | float]]],
    flags: Callable | None = None,
) -> Any:
    """The compiled loop of ``kernel``: ``loop(c, *inputs, *outputs)``, or with ``flags``
    ``loop(c, k, *inputs, *outputs) -> bool``.

    Args:
        kernel: a module-level kernel ``kernel(o, c, *columns)`` of :mod:`graspkit.core.fused`.
        n_inputs: the number of its columns.
        plan: per output, ``(per-grasp shape, per flat entry: the kernel result (int) or a
            constant (float))`` (``fused._plan``); results that no entry names are not stored.
        flags: a module-level ``flags(o, k, x, r) -> bool`` on one grasp's inputs ``x`` and
            results ``r`` (tuples) and constants ``k``: ``True`` where a check may refuse the
            grasp; the loop returns whether any grasp was flagged.
    Returns:
        A numba dispatcher; ``c`` (and ``k``) tuples of floats, the inputs ``(N,)`` float64
        arrays (any strides), the outputs ``(N, *shape)`` float64 arrays (any strides), written
        in place.
    Raises:
        ValueError: ``kernel`` or ``flags`` is not a module-level function (the loop imports it).
    """
    key = (kernel, n_inputs, repr(plan), flags)
    loop = _LOOPS.get(key)
    if loop is not None:
        return loop
    with _LOCK:
        if key not in _LOOPS:
            _LOOPS[key] = _build(kernel, n_inputs, plan, flags)
    return _LOOPS[key]


def _importable(fn: Callable) -> tuple[str, str]:
    module, name = fn.__module__, fn.__qualname__
    if "." in name or getattr(importlib.import_module(module), name, None) is not fn:
        raise ValueError(f"numba_kernels: {module}.{name} is not a module-level function")
    return module, name


def _build(kernel: Callable, n_inputs: int, plan, flags: Callable | None) -> Any:
    module, name = _importable(kernel)
    flags_ref = _importable(flags) if flags is not None else None
    source = _source(module, name, n_inputs, plan, flags_ref)
    _llvm_options()
    h = hashlib.sha256(f"{numba.__version__}|{source}".encode())
    h.update(Path(__file__).read_bytes())  # the ScalarOps overloads are compiled into every loop
    for root in (kernel, flags) if flags is not None else (kernel,):
        for f in (root, *sorted(_helpers(root).values(), key=lambda f: f.__qualname__)):
            _code_digest(f.__code__, h)
    stem = f"loop_{module.replace('.', '_')}_{name}_{h.hexdigest()[:16]}"
    path = cache_dir() / f"{stem}.py"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)  # atomic: concurrent writers produce the same text
    # registered before it runs: numba's cache names the module of the loop it compiles
    name = f"_graspkit_numba_{stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod.loop


BLOCK = 256
"""Grasps per block of the generated loop: the block's results (at most 24 columns) stay in the
L1/L2 cache between the two passes."""

PAD = 8
"""Doubles of padding after each scratch row: rows ``BLOCK`` doubles (2 KiB) apart map onto the
same few L1 sets, and the 20-odd rows a pass touches at once then evict each other (measured on
the L2G decode loop: 40 ns a grasp unpadded, 34 ns with one cache line of padding)."""

VECTORIZE_MEMORY_CHECKS = 2048
"""LLVM's ``-vectorize-memory-check-threshold`` (default 128), set once for the process when the
first loop is built. The block pass reads up to 14 input columns and writes up to 24 result rows
whose addresses LLVM cannot prove disjoint, so it vectorizes only behind runtime overlap checks,
more than the default allows ("loop not vectorized: too many memory checks needed"). Raising the
threshold changes which loops get vectorized, never a result: without ``fastmath`` the vector
code performs the same IEEE operations lane by lane."""

_LLVM_SET = False


def _llvm_options() -> None:
    global _LLVM_SET
    if not _LLVM_SET:
        import llvmlite.binding as llvm

        llvm.set_option("", f"-vectorize-memory-check-threshold={VECTORIZE_MEMORY_CHECKS}")
        _LLVM_SET = True


def _source(module: str, name: str, n_inputs: int, plan, flags: tuple[str, str] | None) -> str:
    """The generated loop, in two passes per block of :data:`BLOCK` grasps:

    1. the kernel on each grasp of the block, its results stored as rows of a ``(R, BLOCK)``
       scratch: a loop of independent lanes that LLVM vectorizes (AVX2: 4 grasps an
       instruction, the kernel's dependency chain run 4-wide instead of one grasp at a time;
       measured on the monograsp decode kernel: 16 ns a grasp vs 60 ns scalar);
    2. the scratch scattered into the outputs' entries, constants included: each output byte is
       written once.
    """
    ins = [f"i{k}" for k in range(n_inputs)]
    outs = [f"o{k}" for k in range(len(plan))]
    used = sorted({e for _, flat in plan for e in flat if isinstance(e, int)})
    row = {e: k for k, e in enumerate(used)}
    x = ", ".join(f"x[{k}, j]" for k in range(n_inputs))
    gather = [f"            x[{k}, j] = {v}[b + j]" for k, v in enumerate(ins)]
    keep = [f"            s[{row[e]}, j] = r[{e}]" for e in used]
    stores = []
    for arr, (shape, flat) in zip(outs, plan, strict=True):
        for pos, entry in enumerate(flat):
            idx = "".join(f", {j}" for j in _unravel(pos, shape))
            value = f"s[{row[entry]}, j]" if isinstance(entry, int) else repr(float(entry))
            stores.append(f"            {arr}[b + j{idx}] = {value}")
    head = ["import numba", "import numpy as np", f"from {module} import {name} as _kernel"]
    if flags is None:
        signature, setup, check, tail = f"c, {', '.join(ins + outs)}", [], [], []
    else:
        head.append(f"from {flags[0]} import {flags[1]} as _flags")
        signature = f"c, k, {', '.join(ins + outs)}"
        setup, tail = ["    bad = False"], ["    return bad"]
        check = [f"            bad = bad | _f(OPS, k, ({x},), r)"]
    return "\n".join(
        [
            f'"""Generated by graspkit.core.numba_kernels for {module}.{name}; do not edit."""',
            *head,
            "from graspkit.core.numba_kernels import BLOCK, OPS, PAD, _jit_tree",
            "",
            "_k = _jit_tree(_kernel, {})",
            *(["_f = _jit_tree(_flags, {})"] if flags is not None else []),
            "",
            "",
            "@numba.njit(cache=True, fastmath=False, error_model='numpy', nogil=True, boundscheck=False)",
            f"def loop({signature}):",
            f"    n = {ins[0]}.shape[0]",
            f"    x = np.empty(({n_inputs}, BLOCK + PAD))",
            f"    s = np.empty(({max(len(used), 1)}, BLOCK + PAD))",
            *setup,
            "    for b in range(0, n, BLOCK):",
            "        m = min(BLOCK, n - b)",
            "        for j in range(m):",
            *gather,
            "        for j in range(m):",
            f"            r = _k(OPS, c, {x})",
            *keep,
            *check,
            "        for j in range(m):",
            *stores,
            *tail,
            "",
        ]
    )


def _unravel(pos: int, shape: tuple[int, ...]) -> tuple[int, ...]:
    idx = []
    for dim in reversed(shape):
        idx.append(pos % dim)
        pos //= dim
    return tuple(reversed(idx))

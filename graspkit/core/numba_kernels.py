"""The codecs' fused kernels compiled with numba: one loop over grasps, no temporaries.

A kernel of :mod:`graspkit.core.fused` is plain arithmetic on its columns plus the few
functions of :class:`~graspkit.core.fused.Ops`, so the same Python function, called on one
grasp's scalars, is also a scalar kernel. :func:`driver` compiles it with numba (nopython,
``fastmath=False``: no reassociation and no multiply-add contraction, so ``+ - * / sqrt`` are
exactly the IEEE operations numpy performs, in the same order; ``error_model="numpy"``: a
division by zero is ``inf``/``NaN`` as in numpy, not an exception; ``cos, sin, atan2`` are
libm's, which may differ from numpy's by an ulp) and wraps it in a generated loop that reads grasp
``i``'s inputs and stores each result straight into the outputs' entries, constants included
(the ``[0, 0, 0, 1]`` row of a pose): each output byte is written once, nothing else is
allocated.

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
    _method("cos", lambda o, x: lambda o, x: math.cos(x))
    _method("sin", lambda o, x: lambda o, x: math.sin(x))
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
        if isinstance(g, types.FunctionType):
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


def _source(module: str, name: str, n_inputs: int, plan, flags: tuple[str, str] | None) -> str:
    ins = [f"i{k}" for k in range(n_inputs)]
    outs = [f"o{k}" for k in range(len(plan))]
    stores = []
    for arr, (shape, flat) in zip(outs, plan, strict=True):
        for pos, entry in enumerate(flat):
            idx = "".join(f", {j}" for j in _unravel(pos, shape))
            value = f"r[{entry}]" if isinstance(entry, int) else repr(float(entry))
            stores.append(f"        {arr}[i{idx}] = {value}")
    x = ", ".join(f"{v}[i]" for v in ins)
    head = ["import numba", f"from {module} import {name} as _kernel"]
    if flags is None:
        signature, setup, check, tail = f"c, {', '.join(ins + outs)}", [], [], []
    else:
        head.append(f"from {flags[0]} import {flags[1]} as _flags")
        signature = f"c, k, {', '.join(ins + outs)}"
        setup, check, tail = ["    bad = False"], [f"        bad = bad | _f(OPS, k, ({x},), r)"], ["    return bad"]
    return "\n".join(
        [
            f'"""Generated by graspkit.core.numba_kernels for {module}.{name}; do not edit."""',
            *head,
            "from graspkit.core.numba_kernels import OPS, _jit_tree",
            "",
            "_k = _jit_tree(_kernel, {})",
            *(["_f = _jit_tree(_flags, {})"] if flags is not None else []),
            "",
            "",
            "@numba.njit(cache=True, fastmath=False, error_model='numpy', nogil=True, boundscheck=False)",
            f"def loop({signature}):",
            *setup,
            f"    for i in range({ins[0]}.shape[0]):",
            f"        r = _k(OPS, c, {x})",
            *stores,
            *check,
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

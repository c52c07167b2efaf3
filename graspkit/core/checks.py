"""One-line input checks shared by every public function (kornia's KORNIA_CHECK style).

Each check raises a typed :mod:`graspkit.core.errors` exception whose message names
the argument and says what was expected and what was found.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from graspkit.core.arrays import Array, default_atol, is_torch, namespace, to_numpy
from graspkit.core.errors import (
    InputTypeError,
    NonFiniteError,
    NotARotationError,
    ShapeError,
    WidthError,
    format_indices,
)


def check_shape(x: Array, trailing: Sequence[int | None], name: str, *, batch_ndim: int | None = None) -> None:
    """Require ``x.shape == (..., *trailing)``; ``None`` in ``trailing`` matches any size.

    Args:
        x: array to check.
        trailing: expected trailing dims, e.g. ``(4, 4)`` for poses, ``()`` for scalars.
        name: argument name used in the error message.
        batch_ndim: if given, the exact number of leading batch dims (e.g. 1 for ``(N, ...)``).
    """
    shape = tuple(getattr(x, "shape", ()))
    n = len(trailing)
    ok = len(shape) >= n and all(t is None or s == t for s, t in zip(shape[len(shape) - n :], trailing, strict=True))
    if ok and batch_ndim is not None:
        ok = len(shape) == n + batch_ndim
    if not ok:
        lead = "(" + ", ".join(["N"] * batch_ndim) if batch_ndim is not None else "(..."
        want = lead + "".join(f", {'*' if t is None else t}" for t in trailing) + ")"
        if want.startswith("(, "):
            want = "(" + want[3:]
        raise ShapeError(f"{name}: expected shape {want}, got {shape}")


def check_finite(x: Array, name: str) -> None:
    """Require every element of ``x`` to be finite (no NaN, no +-inf)."""
    xp = namespace(x)
    finite = xp.isfinite(x)
    if not bool(xp.all(finite)):
        bad = ~to_numpy(finite)
        rows = bad.reshape(bad.shape[0], -1).any(axis=1) if bad.ndim > 1 else bad
        raise NonFiniteError(f"{name}: contains NaN or inf at batch indices {format_indices(rows)}")


def check_same_length(name_a: str, a: Array, name_b: str, b: Array) -> None:
    if a.shape[0] != b.shape[0]:
        raise ShapeError(f"{name_b}: has {b.shape[0]} entries but {name_a} has {a.shape[0]}")


def rotation_error(R: Array) -> Array:
    """Per-matrix deviation from a proper rotation: ``max |R^T R - I|`` plus ``|det R - 1|``.

    Args:
        R: ``(..., 3, 3)`` matrices.
    Returns:
        ``(...)`` non-negative errors.
    """
    xp = namespace(R)
    eye = xp.eye(3, dtype=R.dtype, **({"device": R.device} if is_torch(R) else {}))
    RtR = xp.matmul(xp.matrix_transpose(R), R)
    ortho = xp.max(xp.reshape(xp.abs(RtR - eye), (*R.shape[:-2], 9)), axis=-1)
    # det of a 3x3 as the triple product of its columns (cheaper than a batched LU)
    c0, c1, c2 = R[..., :, 0], R[..., :, 1], R[..., :, 2]
    det = xp.sum(c0 * xp.linalg.cross(c1, c2), axis=-1)
    return ortho + xp.abs(det - 1.0)


def check_rotation(R: Array, name: str, atol: float | None = None) -> None:
    """Require ``(..., 3, 3)`` proper rotations within ``atol`` (default by dtype:
    1e-4 for float32, 1e-8 for float64)."""
    check_shape(R, (3, 3), name)
    tol = default_atol(R) if atol is None else atol
    err = to_numpy(rotation_error(R))
    bad = ~(err <= tol)  # NaN compares False: count it as bad
    if bad.any():
        flat = bad.reshape(-1)
        raise NotARotationError(
            f"{name}: rotation block is not orthonormal with det +1 (tolerance {tol:g}) at indices "
            f"{format_indices(flat)}; worst deviation {float(err.max()):.3g}"
        )


def check_pose(T: Array, name: str, *, batch_ndim: int | None = None) -> None:
    """Require ``(..., 4, 4)`` finite rigid transforms: a proper rotation block and the bottom
    row ``[0, 0, 0, 1]`` (within 1e-6)."""
    check_shape(T, (4, 4), name, batch_ndim=batch_ndim)
    check_finite(T, name)
    check_rotation(T[..., :3, :3], name)
    bottom = to_numpy(T[..., 3, :]).reshape(-1, 4)
    bad = np.abs(bottom - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1) > 1e-6
    if bad.any():
        raise ShapeError(f"{name}: bottom row must be [0, 0, 0, 1] at indices {format_indices(bad)}")


def check_widths(w: Array, name: str, *, max_width: float | None = None, gripper_name: str = "") -> None:
    """Require opening widths ``0 <= w <= max_width * (1 + 1e-6)`` (metres; the upper bound only
    when ``max_width`` is given, ``gripper_name`` names its gripper in the message). NaN is not
    caught here (see :func:`check_finite`)."""
    wn = to_numpy(w)
    neg = wn < 0
    if neg.any():
        raise WidthError(f"{name}: negative width at indices {format_indices(neg.reshape(-1))}")
    if max_width is not None:
        over = wn > max_width * (1 + 1e-6)
        if over.any():
            raise WidthError(
                f"{name}: above the {gripper_name!r} gripper's maximum {max_width} m at indices "
                f"{format_indices(over.reshape(-1))} (largest {float(wn.max()):.4f} m)"
            )


def as_generator(seed: Any, name: str = "seed", error: type[Exception] | None = None) -> np.random.Generator:
    """``seed`` as a ``numpy.random.Generator``: a Generator is returned as is, an integer seeds a
    new one (``numpy.random.default_rng``).

    Raises:
        InputTypeError (or ``error``, a caller's typed error): anything else, naming ``name``.
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return np.random.default_rng(int(seed))
    raise (error or InputTypeError)(
        f"{name}: expected a numpy.random.Generator or an integer seed, got {type(seed).__name__}"
    )

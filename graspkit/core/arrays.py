"""Array-backend helpers: the math core is written once against the array API
standard (via ``array_api_compat``) and runs on numpy and torch arrays alike.

Conventions used throughout graspkit:

* any number of leading batch dimensions ``(...)``; the trailing dims are the
  per-item shape (``(..., 3)`` points, ``(..., 4, 4)`` poses);
* float32 and float64 are supported; integer input is promoted to float64 (numpy)
  or the default float dtype (torch);
* functions never move data between devices: outputs live where inputs live.
"""

from __future__ import annotations

from typing import Any

import array_api_compat
import numpy as np

Array = Any
"""A numpy ``ndarray`` or a ``torch.Tensor`` (anything ``array_api_compat`` knows)."""


def namespace(*arrays: Array) -> Any:
    """Array-API namespace shared by ``arrays`` (``None`` entries are ignored)."""
    present = [a for a in arrays if a is not None]
    return array_api_compat.array_namespace(*present)


def is_torch(x: Array) -> bool:
    return array_api_compat.is_torch_array(x)


def to_numpy(x: Array) -> np.ndarray:
    """Host numpy copy/view of ``x`` (detached, on CPU for torch)."""
    if is_torch(x):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def check_real(x: Array, name: str = "array") -> Array:
    """``x`` as an array (numpy unless it is a tensor), refusing what is not real numbers: strings,
    bytes, objects (a dict, ``None``, a ragged list), complex and bool arrays.

    Raises:
        InputTypeError: naming ``name`` and what was found.
    """
    from graspkit.core.errors import InputTypeError

    if is_torch(x):
        if x.is_complex() or x.dtype == _torch_bool():
            raise InputTypeError(f"{name}: expected real numbers, got a {x.dtype} tensor")
        return x
    if x is None or isinstance(x, (str, bytes, dict)):
        raise InputTypeError(f"{name}: expected an array of real numbers, got {type(x).__name__}")
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as e:  # ragged nested lists
        raise InputTypeError(f"{name}: not an array of real numbers ({e})") from None
    if arr.dtype.kind not in "fiu":
        what = {"b": "bool", "c": "complex"}.get(arr.dtype.kind, f"{arr.dtype} ({type(x).__name__})")
        raise InputTypeError(f"{name}: expected real numbers, got {what} values")
    return arr


def _torch_bool():
    import torch

    return torch.bool


def as_float_array(x: Array, like: Array | None = None, name: str = "array") -> Array:
    """``x`` as a floating array; if ``like`` is given, in its namespace, dtype and device.

    Python scalars, lists and numpy arrays become arrays of ``like``'s backend, so a
    constant such as a platform normal can be combined with torch inputs.

    Raises:
        InputTypeError: ``x`` is not real numbers (:func:`check_real`; ``name`` is named).
    """
    x = check_real(x, name)
    if like is not None:
        xp = namespace(like)
        if is_torch(like):
            import torch

            if is_torch(x):
                return x.to(dtype=like.dtype, device=like.device)
            return torch.as_tensor(np.asarray(x), dtype=like.dtype, device=like.device)
        return xp.asarray(to_numpy(x) if is_torch(x) else x, dtype=like.dtype)
    if is_torch(x):
        return x if x.is_floating_point() else x.to(dtype=_torch_default_float())
    arr = np.asarray(x)
    if not np.issubdtype(arr.dtype, np.floating):
        arr = arr.astype(np.float64)
    return arr


def _torch_default_float():
    import torch

    return torch.get_default_dtype()


def eps_for(x: Array) -> float:
    """Machine epsilon of ``x``'s floating dtype."""
    if is_torch(x):
        import torch

        return float(torch.finfo(x.dtype).eps)
    return float(np.finfo(np.asarray(x).dtype).eps)


def default_atol(x: Array) -> float:
    """Tolerance used for structural checks (orthonormality, unit norm) for ``x``'s dtype:
    1e-4 for float32 (and lower), 1e-8 for float64."""
    return 1e-8 if eps_for(x) < 1e-10 else 1e-4


def smoothstep(x: Any) -> Any:
    """``3 x^2 - 2 x^3`` of ``x`` clipped to ``[0, 1]`` (numpy): 0 at 0, 1 at 1, zero slope at both
    ends (motion profiles, colour ramps, profile blends)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)

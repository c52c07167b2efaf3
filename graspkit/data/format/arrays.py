"""Array coercion and checks of the scene format (shape, dtype, finite, rigid poses, widths): every
failure a :class:`~graspkit.data.format.errors.SceneFormatError` naming the file and array.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from graspkit.core.checks import check_finite, check_pose, check_widths
from graspkit.core.errors import GraspkitError
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.format.errors import SceneFormatError


def _as_float(x: Any, dtype: type, where: str) -> np.ndarray:
    a = np.asarray(x)
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise SceneFormatError(f"{where}: expected a numeric array, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=dtype)


def _as_int(x: Any, dtype: type, where: str) -> np.ndarray:
    a = np.asarray(x)
    if a.size == 0 and a.dtype == np.float64:  # np.array([]) defaults to float64
        a = a.astype(dtype)
    if not np.issubdtype(a.dtype, np.integer):
        raise SceneFormatError(f"{where}: expected an integer array, got dtype {a.dtype}")
    info = np.iinfo(dtype)
    if a.size and (a.min() < info.min or a.max() > info.max):
        raise SceneFormatError(f"{where}: values outside the range of {np.dtype(dtype).name}")
    return np.ascontiguousarray(a, dtype=dtype)


def _as_bool(x: Any, where: str) -> np.ndarray:
    a = np.asarray(x)
    if a.size == 0 and a.dtype == np.float64:
        a = a.astype(bool)
    if a.dtype != np.bool_:
        raise SceneFormatError(f"{where}: expected a bool array, got dtype {a.dtype}")
    return np.ascontiguousarray(a)


def _exact_keys(arrays: Mapping[str, np.ndarray], keys: Sequence[str], where: str) -> None:
    missing = [k for k in keys if k not in arrays]
    extra = [k for k in arrays if k not in keys]
    if missing or extra:
        raise SceneFormatError(f"{where}: expected arrays {list(keys)}; missing {missing}, unexpected {extra}")


def _check_array(a: np.ndarray, shape: tuple[int | None, ...], dtype: Any, where: str) -> None:
    ok = a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise SceneFormatError(f"{where}: expected shape {want}, got {tuple(a.shape)}")
    if a.dtype != np.dtype(dtype):
        raise SceneFormatError(f"{where}: expected dtype {np.dtype(dtype).name}, got {a.dtype}")


@contextmanager
def _as_scene_error() -> Iterator[None]:
    """The core checks' errors (:mod:`graspkit.core.checks`) as :class:`SceneFormatError`."""
    try:
        yield
    except SceneFormatError:
        raise
    except GraspkitError as e:
        raise SceneFormatError(str(e)) from e


def _check_finite(a: np.ndarray, where: str) -> None:
    with _as_scene_error():
        check_finite(a, where)


def _check_poses(a: np.ndarray, where: str) -> None:
    with _as_scene_error():
        check_pose(a, where, batch_ndim=1)


def _check_widths(w: np.ndarray, gripper: ParallelJawGripper, where: str) -> None:
    with _as_scene_error():
        check_finite(w, where)
        check_widths(w, where, max_width=gripper.max_width, gripper_name=gripper.name)

"""Atomic file writes: write to a temporary file in the same directory, fsync, rename.

A reader never sees a half-written file; a crash leaves either the old file or none.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(fileobj)`` on a temporary file next to ``path`` and rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any, **kwargs: Any) -> Path:
    kwargs.setdefault("indent", 2)
    return atomic_write_text(path, json.dumps(obj, **kwargs) + "\n")


def atomic_save_npz(path: str | os.PathLike, **arrays: Any) -> Path:
    """``numpy.savez_compressed`` through :func:`atomic_write` (the name is kept as given)."""
    import numpy as np

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def check_writable_dir(path: str | os.PathLike, name: str, *, create: bool = True) -> Path:
    """Fail early when ``path`` cannot take output files: before any work starts.

    Args:
        path: the directory outputs will go into.
        name: the argument it came from (named in the error).
        create: make the directory (and its parents) when missing.

    Returns:
        ``Path(path)``.

    Raises:
        graspkit.core.errors.OutputPathError: it is a file, cannot be created, or is not writable
            (checked by creating and removing a temporary file in it).
    """
    from graspkit.core.errors import OutputPathError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{name}: {p} exists and is not a directory")
    if not p.exists():
        if not create:
            raise OutputPathError(f"{name}: directory {p} does not exist")
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputPathError(f"{name}: cannot create {p} ({type(e).__name__}: {e.strerror or e})") from e
    try:
        fd, probe = tempfile.mkstemp(prefix=".graspkit-write-check.", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputPathError(f"{name}: {p} is not writable ({type(e).__name__}: {e.strerror or e})") from e
    return p

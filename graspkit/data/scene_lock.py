"""Per-scene locks of a dataset root: safe concurrent writers into one ``output_dir``.

A writer of scene ``k`` holds an exclusive advisory lock (``fcntl.flock``) on
``<root>/.locks/scene_<k>.lock`` for as long as it works on that scene — from checking whether it
is finished, through generating it, to renaming its temporary folder into place. The kernel drops
the lock when the process dies (even by SIGKILL), so a lock never outlives its writer and no lock
file has to be removed. A temporary folder of scene ``k`` whose lock can be taken belongs to no
live writer and may be deleted; one whose lock is held is another process's work in progress.

Locks are re-entrant within a process — they exclude other processes, not other threads of the
holder — (a generator that holds scene ``k``'s lock can call
:func:`graspkit.data.format.write_scene`, which takes it again). Lock files are never deleted
(deleting a lock file another process has open would let two writers in).

``flock`` works across processes of one machine; across machines it works on file systems that
support it (NFS v4 maps it to byte-range locks; Lustre needs ``-o flock``). Where ``fcntl`` does not
exist (Windows) the locks are no-ops and concurrent writers of one scene id are not protected.
"""

from __future__ import annotations

import contextlib
import errno
import os
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

LOCK_DIR = ".locks"
_NO_FLOCK = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL}

_held: dict[str, tuple[int, int]] = {}  # lock path -> (fd, depth) held by this process
_guard = threading.RLock()


def lock_path(root: str | os.PathLike, name: str) -> Path:
    """``<root>/.locks/<name>.lock``."""
    return Path(root) / LOCK_DIR / f"{name}.lock"


def _acquire(path: Path, blocking: bool) -> bool:
    key = str(path.resolve())
    with _guard:
        if key in _held:
            fd, depth = _held[key]
            _held[key] = (fd, depth + 1)
            return True
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        if fcntl is not None:  # not under _guard: waiting here must not stall other locks
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
    except BlockingIOError:
        os.close(fd)
        return False
    except OSError as e:
        if e.errno not in _NO_FLOCK:
            os.close(fd)
            raise
        warnings.warn(
            f"{path.parent}: the file system does not support flock ({e.strerror}); concurrent writers into this "
            "dataset root are not protected",
            RuntimeWarning,
            stacklevel=3,
        )
    except BaseException:
        os.close(fd)
        raise
    with _guard:
        _held[key] = (fd, 1)
    return True


def _release(path: Path) -> None:
    key = str(path.resolve())
    with _guard:
        fd, depth = _held[key]
        if depth > 1:
            _held[key] = (fd, depth - 1)
            return
        del _held[key]
        os.close(fd)  # closing the last descriptor releases the flock


@contextlib.contextmanager
def scene_lock(root: str | os.PathLike, name: str, *, blocking: bool = True) -> Iterator[bool]:
    """Hold the lock of scene folder ``name`` (e.g. ``"scene_000042"``) of dataset ``root``.

    Args:
        root: dataset root (``.locks/`` is created in it).
        name: the scene's folder name.
        blocking: wait for another process to release it (``True``), or yield ``False`` at once
            when it is held elsewhere.

    Yields:
        Whether the lock is held (always ``True`` when ``blocking``).
    """
    path = lock_path(root, name)
    got = _acquire(path, blocking)
    try:
        yield got
    finally:
        if got:
            _release(path)


def held_here(root: str | os.PathLike, name: str) -> bool:
    """Whether this process holds scene ``name``'s lock."""
    key = str(lock_path(root, name).resolve())
    with _guard:
        return key in _held


def held_elsewhere(root: str | os.PathLike, name: str) -> bool:
    """Whether another process holds scene ``name``'s lock now (a live writer is working on it).
    False when this process holds it."""
    path = lock_path(root, name)
    if fcntl is None or not path.parent.is_dir():
        return False
    with scene_lock(root, name, blocking=False) as got:
        return not got

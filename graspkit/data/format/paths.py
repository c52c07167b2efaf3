"""Scene folders of a dataset root: names and paths, listing with filters, completeness, and the
removal of dead writers' temporaries.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np

from graspkit.core.errors import ConfigError
from graspkit.data.format.errors import SceneFormatError
from graspkit.data.format.manifest import SceneManifest, _read_manifest
from graspkit.data.format.spec import _SCENE_DIR_RE, _TEMP_DIR_RE, LAYOUTS, OBJECT_SPLITS, STYLE_SPLITS


def scene_dirname(scene_id: int) -> str:
    """Folder name of a scene: ``scene_{scene_id:06d}``."""
    if isinstance(scene_id, bool) or not isinstance(scene_id, (int, np.integer)) or scene_id < 0:
        raise SceneFormatError(f"scene_id: expected an int >= 0, got {scene_id!r}")
    return f"scene_{int(scene_id):06d}"


def scene_path(root: str | os.PathLike, scene_id: int) -> Path:
    """``root / scene_dirname(scene_id)``."""
    return Path(root) / scene_dirname(scene_id)


def _check_choice(value: str | None, choices: tuple[str, ...], name: str) -> None:
    if value is not None and value not in choices:
        raise ConfigError(f"{name}: expected one of {list(choices)} or None, got {value!r}")


def _scan(
    root: str | os.PathLike,
    *,
    object_split: str | None = None,
    style_split: str | None = None,
    layout: str | None = None,
    need_manifest: bool = False,
) -> list[tuple[Path, SceneManifest | None]]:
    _check_choice(object_split, OBJECT_SPLITS, "object_split")
    _check_choice(style_split, STYLE_SPLITS, "style_split")
    _check_choice(layout, LAYOUTS, "layout")
    root = Path(root)
    if not root.is_dir():
        raise SceneFormatError(f"{root}: not a directory (dataset root)")
    found = []
    for entry in root.iterdir():
        m = _SCENE_DIR_RE.match(entry.name)
        if m is not None and entry.is_dir():
            found.append((int(m.group(1)), entry))
    found.sort()
    filtering = object_split is not None or style_split is not None or layout is not None
    out: list[tuple[Path, SceneManifest | None]] = []
    for _, path in found:
        if not (filtering or need_manifest):
            out.append((path, None))
            continue
        man = _read_manifest(path)
        if object_split is not None and man.object_split != object_split:
            continue
        if style_split is not None and man.style.split != style_split:
            continue
        if layout is not None and man.layout != layout:
            continue
        out.append((path, man))
    return out


def list_scenes(
    root: str | os.PathLike,
    *,
    object_split: str | None = None,
    style_split: str | None = None,
    layout: str | None = None,
) -> list[Path]:
    """Scene folders under ``root``, sorted by scene id, optionally filtered.

    Only folders named ``scene_<digits>`` count; temporaries (``.scene_*.tmp-*``) and other
    entries are ignored. Filtering reads each manifest.

    Args:
        root: dataset root.
        object_split: ``"familiar"``/``"unfamiliar"``/``"procedural"`` or None (any).
        style_split: ``"seen"``/``"unseen"`` or None.
        layout: ``"single"``/``"clutter"`` or None.

    Raises:
        ConfigError: a filter value that is not one of the allowed ones.
        SceneFormatError: ``root`` is not a directory, or (when filtering) a manifest is missing or invalid.
    """
    return [p for p, _ in _scan(root, object_split=object_split, style_split=style_split, layout=layout)]


def scene_is_complete(root: str | os.PathLike, scene_id: int) -> bool:
    """True if the scene folder exists, its manifest is valid and every listed file exists
    (a cheap check: no checksums; use :meth:`Scene.verify_files` for those)."""
    path = scene_path(root, scene_id)
    if not path.is_dir():
        return False
    try:
        manifest = _read_manifest(path)
    except SceneFormatError:
        return False
    return all((path / rel).is_file() for rel in manifest.files)


def clean_stale_temporaries(root: str | os.PathLike, *, older_than_s: float = 0.0) -> list[Path]:
    """Remove the temporary folders (``.scene_*.tmp-<pid>-<hex>``, ``.scene_*.old-<pid>-<hex>``)
    that crashed writers left in ``root``.

    Safe while other writers run: a temporary is removed only when its scene's lock
    (:mod:`graspkit.data.scene_lock`) is free, i.e. no live process is writing that scene.
    ``older_than_s`` additionally keeps temporaries modified less than that many seconds ago.

    Returns:
        The removed paths, sorted.
    """
    from graspkit.data.scene_lock import held_here, scene_lock

    root = Path(root)
    if not root.is_dir():
        return []
    now = time.time()
    removed = []
    for entry in sorted(root.iterdir()):
        m = _TEMP_DIR_RE.match(entry.name)
        if m is None or held_here(root, m.group(1)):  # held here: this process is writing it
            continue
        with scene_lock(root, m.group(1), blocking=False) as free:
            if not free or not entry.is_dir():
                continue  # a live writer owns it (or it was renamed meanwhile)
            if older_than_s > 0 and now - entry.stat().st_mtime < older_than_s:
                continue
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def _clean_own_temporaries(root: Path, name: str) -> None:
    """Remove scene ``name``'s temporaries; the caller holds its lock, so no live writer owns them."""
    prefix = f".{name}."
    for entry in root.iterdir():
        if entry.name.startswith(prefix) and _TEMP_DIR_RE.match(entry.name):
            shutil.rmtree(entry, ignore_errors=True)

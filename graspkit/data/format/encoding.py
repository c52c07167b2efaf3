"""Reading, encoding and decoding of single scene files (PNG, ``.npz``, PLY) and their sha256; every
failure is a :class:`~graspkit.data.format.errors.SceneFormatError` naming the file.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from pathlib import Path

import numpy as np
import trimesh

from graspkit.data.format.errors import SceneFormatError


def _png_bytes(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb, mode="RGB").save(buf, format="PNG")
    return buf.getvalue()


def _decode_png(data: bytes, where: str) -> np.ndarray:
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
            if im.mode != "RGB":
                raise SceneFormatError(f"{where}: expected an 8-bit RGB PNG, got mode {im.mode!r}")
            return np.asarray(im, dtype=np.uint8).copy()
    except SceneFormatError:
        raise
    except Exception as e:  # PIL raises OSError, SyntaxError, ValueError, ... on broken files
        raise SceneFormatError(f"{where}: unreadable PNG ({type(e).__name__}: {e})") from e


def _decode_npz(data: bytes, where: str) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as e:
        raise SceneFormatError(f"{where}: unreadable .npz ({type(e).__name__}: {e})") from e


def _decode_ply(data: bytes, where: str) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(io.BytesIO(data), file_type="ply", process=False, force="mesh")
    except Exception as e:  # trimesh raises many kinds on broken files
        raise SceneFormatError(f"{where}: unreadable PLY ({type(e).__name__}: {e})") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneFormatError(f"{where}: expected a triangle mesh with faces")
    return mesh


def _read_bytes(path: Path, missing: str) -> bytes:
    """The bytes of ``path``; a missing file is a :class:`SceneFormatError` saying ``missing`` (why it
    should exist), an unreadable one one naming the OS error."""
    try:
        return path.read_bytes()
    except FileNotFoundError as e:
        raise SceneFormatError(f"{path}: missing ({missing})") from e
    except OSError as e:
        raise SceneFormatError(f"{path}: unreadable ({type(e).__name__}: {e})") from e


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()

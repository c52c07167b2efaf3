"""Convex decomposition of object meshes for physics.

MuJoCo collides every mesh geom as its convex hull, so a concave object (a mug, a bowl)
must be given as several convex parts for its cavity to exist. :func:`convex_parts` turns a
``trimesh.Trimesh`` into such parts, in the mesh's own frame and units (metres).

Decompositions are deterministic (V-HACD runs single-threaded, CoACD with a fixed seed) and
cached in-process by an exact hash of the vertex and face arrays plus the options, so the
same mesh is decomposed once per process.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from typing import Literal

import numpy as np
import trimesh

from graspkit.sim.errors import MeshError, SimParameterError

DecompositionMethod = Literal["vhacd", "coacd", "hull"]

_DEFAULT_RESOLUTION = {"vhacd": 100_000, "coacd": 2000}
_MIN_PART_VOLUME_FRACTION = 1e-4
"""Parts whose volume is below this fraction of the whole mesh's hull volume are slivers
that MuJoCo cannot compute an inertia for; they are discarded."""

_CACHE_SIZE = 256
_cache: OrderedDict[tuple, tuple[tuple[np.ndarray, np.ndarray], ...]] = OrderedDict()
_cache_lock = threading.Lock()


def check_mesh(mesh: object, name: str) -> trimesh.Trimesh:
    """Require a ``trimesh.Trimesh`` with finite vertices and a convex hull of positive volume.

    Raises:
        MeshError: naming ``name`` and what is wrong.
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshError(f"{name}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.vertices) < 4 or len(mesh.faces) < 4:
        raise MeshError(
            f"{name}: needs at least 4 vertices and 4 faces, got {len(mesh.vertices)} and {len(mesh.faces)}"
        )
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{name}: vertices contain NaN or inf")
    try:
        with np.errstate(invalid="ignore", divide="ignore"):  # trimesh divides by a zero volume
            hull_volume = float(mesh.convex_hull.volume)
    except Exception as exc:  # qhull fails on flat/collinear point sets
        raise MeshError(f"{name}: convex hull cannot be computed (flat or degenerate mesh): {exc}") from exc
    if not hull_volume > 0.0:
        raise MeshError(f"{name}: convex hull has zero volume (flat or degenerate mesh)")
    return mesh


def mesh_digest(mesh: trimesh.Trimesh) -> str:
    """SHA-256 of the exact float64 vertices and int64 faces (unlike ``identifier_hash``,
    which is meant to be invariant to rigid motion)."""
    h = hashlib.sha256()
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    h.update(np.asarray(v.shape, dtype=np.int64).tobytes())
    h.update(v.tobytes())
    h.update(np.asarray(f.shape, dtype=np.int64).tobytes())
    h.update(f.tobytes())
    return h.hexdigest()


def clear_convex_cache() -> None:
    """Forget every cached decomposition."""
    with _cache_lock:
        _cache.clear()


def convex_parts(
    mesh: trimesh.Trimesh,
    *,
    max_parts: int = 16,
    method: DecompositionMethod = "vhacd",
    resolution: int | None = None,
) -> list[trimesh.Trimesh]:
    """Approximate convex decomposition of ``mesh``, in the mesh's frame.

    A convex mesh (``mesh.is_convex``), ``method="hull"`` or ``max_parts == 1`` gives the single
    convex hull. Otherwise V-HACD (``vhacdx`` through ``trimesh.decomposition``) or CoACD splits
    the mesh; each returned part is the convex hull of one piece. Pieces thinner than
    ``1e-4`` of the hull volume are discarded (MuJoCo rejects them). Parts may overlap a little,
    so the sum of part volumes can exceed the mesh volume: give bodies an explicit mass (see
    :meth:`graspkit.sim.mjcf.SceneBuilder.add_free_body`).

    Args:
        mesh: closed triangle mesh (metres). Non-watertight meshes work with V-HACD (it
            voxelises) but the result is less reliable.
        max_parts: upper bound on the number of parts (V-HACD ``maxConvexHulls``, CoACD
            ``max_convex_hull``), ``>= 1``.
        method: ``"vhacd"``, ``"coacd"`` or ``"hull"``.
        resolution: V-HACD voxel count (default 100 000) or CoACD sampling resolution
            (default 2000); ignored by ``"hull"``. Lower is faster and coarser.

    Returns:
        New ``trimesh.Trimesh`` convex parts (a fresh copy on every call; the cache is not
        exposed to mutation), in a deterministic order.

    Raises:
        MeshError: bad mesh, or a decomposition that produced no usable part.
        SimParameterError: unknown ``method``, ``max_parts < 1`` or ``resolution < 1``.
    """
    if method not in ("vhacd", "coacd", "hull"):
        raise SimParameterError(f"method: expected 'vhacd', 'coacd' or 'hull', got {method!r}")
    if isinstance(max_parts, bool) or not isinstance(max_parts, (int, np.integer)) or max_parts < 1:
        raise SimParameterError(f"max_parts: expected an integer >= 1, got {max_parts!r}")
    if resolution is not None and (
        isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or resolution < 1
    ):
        raise SimParameterError(f"resolution: expected an integer >= 1 or None, got {resolution!r}")
    check_mesh(mesh, "mesh")

    convex = method == "hull" or max_parts == 1 or bool(mesh.is_convex)
    if convex:
        key: tuple = (mesh_digest(mesh), "hull")
    else:
        res = int(resolution) if resolution is not None else _DEFAULT_RESOLUTION[method]
        key = (mesh_digest(mesh), method, int(max_parts), res)

    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
    if hit is None:
        hull = mesh.convex_hull
        if convex:
            pieces = [(np.asarray(hull.vertices), np.asarray(hull.faces))]
        elif method == "vhacd":
            pieces = _vhacd(mesh, int(max_parts), key[3])
        else:
            pieces = _coacd(mesh, int(max_parts), key[3])
        hit = _hull_parts(pieces, float(hull.volume))
        if not hit:
            raise MeshError(f"mesh: {method} decomposition produced no part of positive volume; try method='hull'")
        with _cache_lock:
            _cache[key] = hit
            while len(_cache) > _CACHE_SIZE:
                _cache.popitem(last=False)
    return [trimesh.Trimesh(vertices=v.copy(), faces=f.copy(), process=False) for v, f in hit]


def _vhacd(mesh: trimesh.Trimesh, max_parts: int, resolution: int) -> list[tuple[np.ndarray, np.ndarray]]:
    from trimesh.decomposition import convex_decomposition

    # asyncACD=False: the threaded variant does not promise a reproducible order.
    out = convex_decomposition(mesh, maxConvexHulls=max_parts, resolution=resolution, asyncACD=False)
    return [(np.asarray(p["vertices"]), np.asarray(p["faces"])) for p in out]


def _coacd(mesh: trimesh.Trimesh, max_parts: int, resolution: int) -> list[tuple[np.ndarray, np.ndarray]]:
    import coacd

    coacd.set_log_level("error")
    cmesh = coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64))
    out = coacd.run_coacd(cmesh, max_convex_hull=max_parts, resolution=resolution, seed=0)
    return [(np.asarray(v), np.asarray(f)) for v, f in out]


def _hull_parts(
    pieces: list[tuple[np.ndarray, np.ndarray]], whole_volume: float
) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    parts = []
    for v, _f in pieces:
        if len(v) < 4:
            continue
        try:
            hull = trimesh.convex.convex_hull(np.asarray(v, dtype=np.float64))
        except Exception:  # qhull on a flat sliver
            continue
        if not hull.volume > _MIN_PART_VOLUME_FRACTION * whole_volume:
            continue
        vert = np.array(hull.vertices, dtype=np.float64)
        face = np.array(hull.faces, dtype=np.int64)
        vert.setflags(write=False)
        face.setflags(write=False)
        parts.append((vert, face))
    return tuple(parts)

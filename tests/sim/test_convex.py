"""Convex decomposition: convex meshes give their hull, a cup keeps its cavity, caching, errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspkit.sim import MeshError, SimParameterError, convex_parts
from graspkit.sim.convex import mesh_digest

from .conftest import CUP_FLOOR, CUP_HEIGHT, CUP_INNER_R, CUP_OUTER_R, FAST_DECOMPOSITION, make_box, make_cylinder


def _inside_any(parts: list[trimesh.Trimesh], points: np.ndarray) -> np.ndarray:
    inside = np.zeros(len(points), dtype=bool)
    for p in parts:
        inside |= p.contains(points)
    return inside


@pytest.mark.parametrize("make", [make_box, make_cylinder])
def test_convex_mesh_is_its_hull(make):
    mesh = make()
    parts = convex_parts(mesh, method="vhacd")
    assert len(parts) == 1
    assert parts[0].is_convex
    assert parts[0].volume == pytest.approx(mesh.convex_hull.volume, rel=1e-9)


def test_hull_method_of_concave_mesh(cup):
    (hull,) = convex_parts(cup, method="hull")
    assert hull.volume == pytest.approx(cup.convex_hull.volume, rel=1e-9)


def test_cup_keeps_its_cavity(cup, cup_parts):
    assert len(cup_parts) > 1
    assert all(p.is_convex for p in cup_parts)
    rng = np.random.default_rng(0)
    n = 2000
    r = np.sqrt(rng.uniform(0, 1, n)) * CUP_INNER_R
    a = rng.uniform(0, 2 * np.pi, n)
    cavity = np.stack([r * np.cos(a), r * np.sin(a), rng.uniform(CUP_FLOOR, CUP_HEIGHT, n)], axis=1)
    blocked = _inside_any(cup_parts, cavity)
    # The hulls of wall pieces span chords of the inner circle and V-HACD works on voxels, so the
    # parts reach a few mm into the cavity (measured <= 6.5 mm), but never deeper than 8 mm, and
    # most of the cavity stays free.
    depth = np.minimum(CUP_INNER_R - r, cavity[:, 2] - CUP_FLOOR)
    assert not blocked[depth > 0.008].any()
    assert blocked.mean() < 0.25
    a, cavity = a[:300], cavity[:300]
    # Points in the middle of the wall and of the floor are covered.
    wall_r = 0.5 * (CUP_INNER_R + CUP_OUTER_R)
    wall = np.stack([wall_r * np.cos(a), wall_r * np.sin(a), rng.uniform(0.01, CUP_HEIGHT - 0.01, 300)], axis=1)
    floor = np.concatenate([cavity[:, :2], np.full((300, 1), CUP_FLOOR / 2)], axis=1)
    assert _inside_any(cup_parts, wall).mean() > 0.97
    assert _inside_any(cup_parts, floor).mean() > 0.97


def test_coacd_keeps_the_cavity():
    # An open box (5 walls) is cheap for CoACD and still concave.
    outer = trimesh.creation.box((0.06, 0.06, 0.04))
    inner = trimesh.creation.box((0.05, 0.05, 0.04))
    inner.apply_translation([0, 0, 0.005])
    tray = trimesh.boolean.difference([outer, inner], engine="manifold")
    parts = convex_parts(tray, method="coacd", max_parts=8, resolution=500)
    assert 1 < len(parts) <= 8
    assert not _inside_any(parts, np.array([[0.0, 0.0, 0.0], [0.01, -0.01, 0.01]])).any()


def test_deterministic_and_cached(cup, cup_parts):
    from graspkit.sim import clear_convex_cache

    again = convex_parts(cup, **FAST_DECOMPOSITION)  # cache hit
    assert [np.array_equal(a.vertices, b.vertices) for a, b in zip(again, cup_parts)] == [True] * len(cup_parts)
    clear_convex_cache()
    fresh = convex_parts(cup, **FAST_DECOMPOSITION)  # recomputed
    assert len(fresh) == len(cup_parts)
    assert all(np.array_equal(a.vertices, b.vertices) for a, b in zip(fresh, cup_parts))


def test_returned_parts_do_not_alias_the_cache():
    box = make_box()
    first = convex_parts(box)
    first[0].vertices[:] = 0.0
    assert convex_parts(box)[0].volume > 0.0


def test_digest_is_exact_not_motion_invariant():
    a, b = make_box(), make_box()
    assert mesh_digest(a) == mesh_digest(b)
    b.vertices = b.vertices + np.array([1e-9, 0.0, 0.0])  # apply_translation skips near-identity transforms
    assert mesh_digest(a) != mesh_digest(b)


def test_bad_inputs():
    with pytest.raises(MeshError, match=r"trimesh\.Trimesh"):
        convex_parts("not a mesh")
    flat = trimesh.Trimesh(
        vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], faces=[[0, 1, 2], [1, 3, 2], [0, 2, 1], [1, 2, 3]]
    )
    with pytest.raises(MeshError, match=r"zero volume|degenerate"):
        convex_parts(flat)
    nan_box = make_box()
    nan_box.vertices[0, 0] = np.nan
    with pytest.raises(MeshError, match="NaN"):
        convex_parts(nan_box)
    with pytest.raises(SimParameterError, match="method"):
        convex_parts(make_box(), method="bogus")
    with pytest.raises(SimParameterError, match="max_parts"):
        convex_parts(make_box(), max_parts=0)
    with pytest.raises(SimParameterError, match="resolution"):
        convex_parts(make_box(), resolution=-5)

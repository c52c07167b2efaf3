"""Shared meshes for the simulation tests (metres; object frames stand upright on z = 0)."""

from __future__ import annotations

import pytest
import trimesh

from graspkit.sim import convex_parts

CUP_OUTER_R, CUP_INNER_R, CUP_HEIGHT, CUP_FLOOR = 0.04, 0.034, 0.10, 0.006
FAST_DECOMPOSITION = {"max_parts": 12, "resolution": 20_000}


def make_cup() -> trimesh.Trimesh:
    """Hollow cylinder cup: bottom at z = 0, rim at z = 0.10, floor 6 mm thick, wall 6 mm."""
    outer = trimesh.creation.cylinder(radius=CUP_OUTER_R, height=CUP_HEIGHT, sections=32)
    inner = trimesh.creation.cylinder(radius=CUP_INNER_R, height=CUP_HEIGHT, sections=32)
    inner.apply_translation([0.0, 0.0, CUP_FLOOR])
    cup = trimesh.boolean.difference([outer, inner], engine="manifold")
    cup.apply_translation([0.0, 0.0, CUP_HEIGHT / 2])
    return cup


def make_box(extents=(0.08, 0.05, 0.03)) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents)
    box.apply_translation([0.0, 0.0, extents[2] / 2])
    return box


def make_cylinder(radius=0.03, height=0.12) -> trimesh.Trimesh:
    cyl = trimesh.creation.cylinder(radius=radius, height=height, sections=24)
    cyl.apply_translation([0.0, 0.0, height / 2])
    return cyl


def make_sphere(radius=0.03) -> trimesh.Trimesh:
    sph = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    sph.apply_translation([0.0, 0.0, radius])
    return sph


@pytest.fixture(scope="session")
def cup() -> trimesh.Trimesh:
    return make_cup()


@pytest.fixture(scope="session")
def cup_parts(cup) -> list[trimesh.Trimesh]:
    return convex_parts(cup, **FAST_DECOMPOSITION)


@pytest.fixture(scope="session")
def five_objects(cup, cup_parts):
    """Box, cylinder, sphere, cup, capsule (centred on its origin) and their convex parts."""
    meshes = [make_box(), make_cylinder(), make_sphere(), cup, trimesh.creation.capsule(height=0.08, radius=0.02)]
    parts = [convex_parts(m, **FAST_DECOMPOSITION) if m is not cup else cup_parts for m in meshes]
    return meshes, parts

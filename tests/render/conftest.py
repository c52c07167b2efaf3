"""Shared fixtures for the renderer tests: tiny cameras, spheres with analytic ground truth."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.render import EnvironmentLight, RenderObject, SceneStyle, TableGeometry

FAR_TABLE = TableGeometry(size_xy=(0.01, 0.01), center_xy=(5.0, 5.0))
"""A table far outside every test camera's view (scenes of floating objects)."""


def translation(x: float, y: float, z: float) -> np.ndarray:
    return se3.pose_from_rotmat_translation(np.eye(3), np.array([x, y, z], dtype=np.float64))


def sphere(center, radius: float, material: str = "normal", rgb=(0.8, 0.8, 0.8), subdivisions: int = 4) -> RenderObject:
    return RenderObject(trimesh.creation.icosphere(subdivisions, radius), translation(*center), material, rgb)


def box(center, extents, material: str = "normal", rgb=(0.8, 0.8, 0.8)) -> RenderObject:
    return RenderObject(trimesh.creation.box(extents), translation(*center), material, rgb)


def ray_sphere_naive(K: CameraIntrinsics, center_cam: np.ndarray, radius: float):
    """Reference, pixel by pixel from the equations: hit mask, depth z and outward unit normal of
    the first intersection of each pixel-centre ray with a sphere (camera frame)."""
    hit = np.zeros((K.height, K.width), dtype=bool)
    depth = np.zeros((K.height, K.width))
    normal = np.zeros((K.height, K.width, 3))
    for v in range(K.height):
        for u in range(K.width):
            d = np.array([(u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0])
            # |t d - c|^2 = r^2  ->  (d.d) t^2 - 2 (d.c) t + (c.c - r^2) = 0, smaller root.
            a, b, c = d @ d, d @ center_cam, center_cam @ center_cam - radius**2
            disc = b * b - a * c
            if disc < 0:
                continue
            t = (b - np.sqrt(disc)) / a
            hit[v, u], depth[v, u] = True, t * d[2]
            normal[v, u] = (t * d - center_cam) / radius
    return hit, depth, normal


@pytest.fixture
def oblique_camera() -> tuple[CameraIntrinsics, np.ndarray]:
    """96 x 128 camera, principal point well off the image centre, looking obliquely down."""
    K = CameraIntrinsics(fx=120.0, fy=120.0, cx=70.2, cy=41.3, width=128, height=96)
    return K, se3.look_at([0.35, -0.4, 0.5], [0.02, 0.01, 0.05])


@pytest.fixture
def tiny_camera() -> tuple[CameraIntrinsics, np.ndarray]:
    """48 x 64 camera above the table looking down at the origin."""
    K = CameraIntrinsics(fx=60.0, fy=60.0, cx=31.0, cy=24.5, width=64, height=48)
    return K, se3.look_at([0.25, -0.35, 0.45], [0.0, 0.0, 0.03])


@pytest.fixture
def uniform_style() -> SceneStyle:
    """Uniform white sky of radiance 0.5, black background."""
    return SceneStyle(
        name="uniform",
        environment=EnvironmentLight(zenith=(0.5,) * 3, horizon=(0.5,) * 3, ground=(0.5,) * 3),
        background_rgb=(0.0, 0.0, 0.0),
    )


@pytest.fixture(scope="session")
def rt():
    """Helpers shared by the test modules (pytest's importlib mode cannot import a sibling module)."""
    from types import SimpleNamespace

    return SimpleNamespace(
        FAR_TABLE=FAR_TABLE,
        translation=translation,
        sphere=sphere,
        box=box,
        ray_sphere_naive=ray_sphere_naive,
    )

"""Ground-truth geometry from Mitsuba: projection, depth = camera z, normals, instance ids."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.render import TableGeometry, render_geometry
from graspkit.render.scene import crease_vertex_normals


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


class TestSphereAgainstAnalyticRayCast:
    """A sphere at a known world point, seen by an oblique camera with an off-centre principal
    point, against a pixel-by-pixel analytic ray-sphere reference."""

    CENTER = np.array([0.02, 0.01, 0.05])
    RADIUS = 0.05

    @pytest.fixture
    def scene(self, oblique_camera, rt):
        K, T = oblique_camera
        geom = render_geometry([rt.sphere(self.CENTER, self.RADIUS)], K, T, table=rt.FAR_TABLE)
        center_cam = se3.transform_points(se3.pose_inverse(T), self.CENTER)
        return K, T, geom, center_cam, rt.ray_sphere_naive(K, center_cam, self.RADIUS)

    def test_mask_is_the_analytic_silhouette_and_centroid_is_the_projection(self, scene):
        K, _, geom, center_cam, (hit, _, _) = scene
        mask = geom.instance == 1
        assert mask.sum() > 150
        # Pixel-exact except, at most, a few centres within the tessellation sag of the silhouette.
        assert np.sum(mask != hit) <= 2
        rows, cols = np.nonzero(mask)
        centroid = np.array([cols.mean(), rows.mean()])
        # 0.1 px covers the pixel-centre discretisation of a 236-pixel disc and the perspective
        # shift of the silhouette's centre (< 0.01 px here).
        np.testing.assert_allclose(centroid, K.project(center_cam), atol=0.1)
        # An error in the principal point or the axis flip would move it by pixels.
        assert np.all(geom.instance[~mask] == -1)

    def test_depth_is_camera_z(self, scene):
        K, _, geom, center_cam, (hit, depth, normal) = scene
        both = hit & (geom.instance == 1)
        cos_incidence = -np.sum(normal * _unit(K.pixel_rays()), axis=-1)
        frontal = both & (cos_incidence > 0.5)
        # Icosphere of 5120 faces inscribed in the sphere: sag <= 4e-5 m, / cos(incidence) <= 2.
        np.testing.assert_allclose(geom.depth[frontal], depth[frontal], atol=1e-4)
        assert np.abs(geom.depth[both] - depth[both]).max() < 1e-3
        assert np.all(geom.depth[~both] == 0.0)
        # The ray through the centre's projection meets the sphere one radius before the centre:
        # z = c_z (1 - r / |c|) (the nearest pixel centre is within half a pixel of that ray).
        u, v = np.rint(K.project(center_cam)).astype(int)
        assert geom.depth[v, u] == pytest.approx(depth[v, u], abs=1e-4)
        expected = center_cam[2] * (1.0 - self.RADIUS / np.linalg.norm(center_cam))
        assert geom.depth[v, u] == pytest.approx(expected, abs=5e-4)

    def test_normals_match_the_analytic_sphere_normal(self, scene):
        K, _, geom, _, (hit, _, normal) = scene
        interior = ndimage.binary_erosion(hit, iterations=1) & (geom.instance == 1)
        err = _angle_deg(geom.normals[interior].astype(np.float64), normal[interior])
        assert err.max() < 1.0
        assert np.median(err) < 0.2
        np.testing.assert_allclose(np.linalg.norm(geom.normals[geom.instance == 1], axis=-1), 1.0, atol=1e-5)
        # Towards the camera: n . view_ray <= 0 on every valid pixel; zero where nothing is hit.
        assert np.all(np.sum(geom.normals * K.pixel_rays(), axis=-1) <= 1e-7)
        assert np.all(geom.normals[geom.instance == -1] == 0.0)


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def test_table_top_depth_and_normal_are_the_plane_z0(rt):
    """Table only, seen from straight above at an angle: depth and normal of the plane z = 0."""
    K = CameraIntrinsics(fx=50.0, fy=50.0, cx=29.0, cy=20.0, width=64, height=48)
    T = se3.look_at([0.05, -0.3, 0.6], [0.0, 0.0, 0.0])
    table = TableGeometry(size_xy=(0.5, 0.4), center_xy=(0.02, -0.01), thickness=0.05)
    geom = render_geometry([], K, T, table=table)
    rays_cam = K.pixel_rays()
    rays_world = rays_cam @ T[:3, :3].T
    s = -T[2, 3] / rays_world[..., 2]  # ray parameter where world z = 0 (ray z_cam = 1 -> depth = s)
    p = T[:3, 3] + s[..., None] * rays_world
    (x0, y0, _), (x1, y1, _) = table.bounds()
    inside = (p[..., 0] > x0 + 0.01) & (p[..., 0] < x1 - 0.01) & (p[..., 1] > y0 + 0.01) & (p[..., 1] < y1 - 0.01)
    outside = (p[..., 0] < x0 - 0.01) | (p[..., 0] > x1 + 0.01) | (p[..., 1] < y0 - 0.01) | (p[..., 1] > y1 + 0.01)
    assert inside.sum() > 500 and outside.sum() > 50
    assert np.all(geom.instance[inside] == 0)
    np.testing.assert_allclose(geom.depth[inside], s[inside], rtol=1e-5)
    up_cam = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(geom.normals[inside], np.broadcast_to(up_cam, geom.normals[inside].shape), atol=1e-5)
    # Beyond the edge the camera sees the table's side faces or nothing, never the top.
    assert np.all(geom.depth[outside & (geom.instance == -1)] == 0.0)


def test_instance_ids_follow_object_order_and_see_through_drops_glass(tiny_camera, rt):
    K, T = tiny_camera
    objects = [
        rt.sphere((-0.08, 0.0, 0.04), 0.04, "normal"),
        rt.sphere((0.08, 0.0, 0.04), 0.04, "transparent"),
        rt.box((0.0, 0.09, 0.03), (0.05, 0.05, 0.06), "reflective"),
    ]
    geom = render_geometry(objects, K, T)
    T_cam_from_world = se3.pose_inverse(T)
    for k, obj in enumerate(objects, start=1):
        uv = K.project(se3.transform_points(T_cam_from_world, obj.T_world_from_obj[:3, 3]))
        u, v = np.rint(uv).astype(int)
        assert geom.instance[v, u] == k, f"object {k - 1} should be seen at its projection {uv}"
    assert set(np.unique(geom.instance)) == {-1, 0, 1, 2, 3}
    assert geom.materials == ("normal", "transparent", "reflective")
    glass = geom.instance == 2
    behind = geom.see_through
    # Without the glass the same pixels see the table (or the sphere's neighbours), farther away.
    assert not np.any(behind.instance == 2)
    assert np.all(behind.depth[glass] > geom.depth[glass] + 0.01)
    assert set(np.unique(behind.instance[glass])) <= {0}
    # Elsewhere the see-through layer is identical.
    np.testing.assert_array_equal(behind.instance[~glass], geom.instance[~glass])
    np.testing.assert_array_equal(behind.depth[~glass], geom.depth[~glass])
    # Without glass there is nothing to remove: the layer is the first hit.
    plain = render_geometry(objects[:1], K, T)
    np.testing.assert_array_equal(plain.see_through.depth, plain.depth)


def test_geometry_is_deterministic(tiny_camera, rt):
    K, T = tiny_camera
    objects = [rt.sphere((0.0, 0.0, 0.04), 0.04)]
    a, b = render_geometry(objects, K, T), render_geometry(objects, K, T)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.normals, b.normals)
    assert a.depth.dtype == np.float32 and a.normals.dtype == np.float32 and a.instance.dtype == np.int32


class TestCreaseNormals:
    def test_box_keeps_sharp_edges(self):
        mesh = trimesh.creation.box((1.0, 2.0, 3.0))
        V, F, N = crease_vertex_normals(mesh.vertices, mesh.faces, 30.0)
        np.testing.assert_allclose(N, np.repeat(mesh.face_normals, 3, axis=0), atol=1e-12)
        np.testing.assert_array_equal(V[F], mesh.vertices[mesh.faces])

    def test_box_fully_smoothed_gives_diagonals(self):
        mesh = trimesh.creation.box((1.0, 1.0, 1.0))
        V, _, N = crease_vertex_normals(mesh.vertices, mesh.faces, 180.0)
        # Angle weighting: every cube corner sees 90 degrees of each of 3 orthogonal faces, however
        # the faces are split into triangles.
        np.testing.assert_allclose(N, V / np.linalg.norm(V, axis=1, keepdims=True), atol=1e-12)

    def test_matches_naive_reference(self):
        mesh = trimesh.creation.cylinder(radius=0.3, height=0.5, sections=7)
        crease = 40.0
        _, _, N = crease_vertex_normals(mesh.vertices, mesh.faces, crease)
        face_n, V = mesh.face_normals, mesh.vertices
        expected = []
        for f, face in enumerate(mesh.faces):
            for vertex in face:
                acc = np.zeros(3)
                for g, other in enumerate(mesh.faces):
                    if vertex in other and (g == f or face_n[f] @ face_n[g] >= np.cos(np.deg2rad(crease))):
                        i = list(other).index(vertex)
                        a, b = V[other[(i + 1) % 3]] - V[vertex], V[other[(i + 2) % 3]] - V[vertex]
                        angle = np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))
                        acc += angle * face_n[g]
                expected.append(acc / np.linalg.norm(acc))
        np.testing.assert_allclose(N, np.array(expected), atol=1e-12)

    def test_icosphere_normals_are_radial(self):
        mesh = trimesh.creation.icosphere(3, 1.0)
        V, _, N = crease_vertex_normals(mesh.vertices, mesh.faces, 30.0)
        assert _angle_deg(N, V / np.linalg.norm(V, axis=1, keepdims=True)).max() < 0.5


def test_table_mesh_is_a_closed_outward_box():
    table = TableGeometry(size_xy=(0.6, 0.4), center_xy=(0.1, -0.2), thickness=0.03)
    V, F, uv = table.mesh_arrays()
    mesh = trimesh.Trimesh(V, F, process=True)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(0.6 * 0.4 * 0.03)  # positive volume: outward faces
    np.testing.assert_allclose(mesh.bounds, [[-0.2, -0.4, -0.03], [0.4, 0.0, 0.0]])
    np.testing.assert_allclose(uv[:4], V[:4, :2])  # top face: uv = world (x, y) in metres


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    crease=st.floats(0.0, 180.0),
    sections=st.integers(3, 12),
)
def test_crease_normals_are_unit_and_rotate_with_the_mesh(seed, crease, sections):
    mesh = trimesh.creation.cylinder(radius=0.2, height=0.3, sections=sections)
    R = se3.random_rotmat(1, np.random.default_rng(seed))[0]
    _, _, N = crease_vertex_normals(mesh.vertices, mesh.faces, crease)
    _, _, N_rot = crease_vertex_normals(mesh.vertices @ R.T, mesh.faces, crease)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(N_rot, N @ R.T, atol=1e-9)
    # With a crease angle <= 90 degrees, every face averaged into a corner is within 90 degrees of
    # the corner's own face, so the corner normal stays in that face's front half-space.
    if crease <= 90.0:
        face_normals = np.repeat(mesh.face_normals, 3, axis=0)
        assert np.all(np.sum(N * face_normals, axis=1) > 0.0)

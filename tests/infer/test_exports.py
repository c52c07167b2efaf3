"""Grasp exporters: GraspNet-1Billion 17 columns (hand-worked rows, round trips, frames), graspkit
npz / JSON, ACRONYM keys; readers reject bad files with typed errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings

from graspkit.core import se3
from graspkit.core.errors import FieldError, NonFiniteError, NotARotationError, ShapeError, WidthError
from graspkit.core.grasps import GraspSet, grasp_pose_errors
from graspkit.core.gripper import ParallelJawGripper
from graspkit.infer import exports as ex
from graspkit.testing import random_tabletop_grasps, tabletop_context, tabletop_grasp_sets

PANDA = ParallelJawGripper.panda()


def _grasps(n=20, seed=0, frame="base"):
    return random_tabletop_grasps(n, np.random.default_rng(seed), tabletop_context(), frame=frame)


def _only_file(tmp_path, name):
    assert sorted(p.name for p in tmp_path.iterdir()) == [name], "atomic write left a temporary behind"


# ------------------------------------------------------------------------------ GraspNet, by hand
def test_graspnet_identity_pose_hand_worked():
    # canonical identity: approach +z, closing +x, y = +y; hand base at the origin
    g = GraspSet(np.eye(4)[None], np.array([0.04]), "camera", scores=np.array([0.9]), gripper=PANDA)
    row = ex.to_graspnet_array(g)[0]
    # graspnet x = approach = (0,0,1), y = closing = (1,0,0), z = x cross y = (0,1,0): columns of R
    R_gn = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    expected = np.concatenate([[0.9, 0.04, 0.02, 0.1122 - 0.1034], R_gn.reshape(9), [0.0, 0.0, 0.1034], [-1.0]])
    np.testing.assert_allclose(row, expected, atol=1e-15)
    assert ex.GRASPNET_COLUMNS[4:7] == ("rotation_00", "rotation_01", "rotation_02")  # row-major


def test_graspnet_rotated_pose_hand_worked():
    # closing along camera +y, approach along camera +z -> canonical y = z x x = (-1, 0, 0)
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    T = se3.pose_from_rotmat_translation(R, np.array([0.1, 0.2, 0.3]))
    g = GraspSet(T[None], np.array([0.05]), "camera", scores=np.array([0.5]), gripper=PANDA)
    row = ex.to_graspnet_array(g, height=0.01, object_ids=np.array([7]))[0]
    R_gn = row[4:13].reshape(3, 3)
    np.testing.assert_allclose(R_gn, [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(row[13:16], [0.1, 0.2, 0.3 + 0.1034], atol=1e-15)
    assert row[1] == 0.05 and row[2] == 0.01 and row[16] == 7.0
    # graspnetAPI's fingertips (translation + depth * x_gn) are the Panda fingertips
    np.testing.assert_allclose(row[13:16] + row[3] * R_gn[:, 0], [0.1, 0.2, 0.3 + 0.1122], atol=1e-15)


# ------------------------------------------------------------------------------ GraspNet, properties
@pytest.mark.parametrize("anchor", ["fingertips", "center"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_graspnet_round_trip(anchor, dtype):
    g = _grasps(frame="camera")
    g = GraspSet(g.poses.astype(dtype), g.widths.astype(dtype), "camera", scores=g.scores.astype(dtype), gripper=PANDA)
    ids = np.arange(len(g)) % 5
    a = ex.to_graspnet_array(g, object_ids=ids)
    assert a.shape == (len(g), 17) and a.dtype == dtype
    back = ex.from_graspnet_array(a, "camera", anchor=anchor)
    dt, dr, dw = grasp_pose_errors(back.grasps, g, symmetric=False)  # strict: P1 stays P1
    tol = 1e-12 if dtype == np.float64 else 2e-6
    assert dt.max() < tol and dr.max() < 10 * tol and dw.max() == 0
    np.testing.assert_array_equal(back.grasps.scores, g.scores)
    np.testing.assert_array_equal(back.object_ids, ids)
    np.testing.assert_allclose(back.grasps.contacts, g.contact_points(), atol=tol)
    assert back.grasps.frame == "camera"


@settings(max_examples=30, deadline=None)
@given(tabletop_grasp_sets(n_max=6, frame="camera"))
def test_graspnet_columns_are_approach_closing_and_their_cross(grasps):
    a = ex.to_graspnet_array(grasps)
    R_gn = a[:, 4:13].reshape(-1, 3, 3)
    np.testing.assert_allclose(R_gn[:, :, 0], grasps.approach, atol=1e-15)
    np.testing.assert_allclose(R_gn[:, :, 1], grasps.closing, atol=1e-15)
    np.testing.assert_allclose(R_gn[:, :, 2], np.cross(R_gn[:, :, 0], R_gn[:, :, 1]), atol=1e-12)
    np.testing.assert_allclose(a[:, 13:16], grasps.contact_points().mean(axis=1), atol=1e-12)
    back = ex.from_graspnet_array(a, "camera").grasps
    assert grasp_pose_errors(back, grasps, symmetric=False)[0].max() < 1e-12


def test_graspnet_frame_conversion_to_camera():
    ctx = tabletop_context()
    g_base = _grasps()
    T_cam_from_base = se3.pose_inverse(ctx.T_base_from_cam)
    a = ex.to_graspnet_array(g_base, T_target_from_frame=T_cam_from_base, target_frame="camera")
    np.testing.assert_allclose(a, ex.to_graspnet_array(ctx.grasps_in(g_base, "camera", "test")), atol=1e-12)
    back = ex.from_graspnet_array(a, "camera").grasps.transformed(ctx.T_base_from_cam, "base")
    assert grasp_pose_errors(back, g_base, symmetric=False)[0].max() < 1e-12
    with pytest.raises(FieldError, match="target_frame"):
        ex.to_graspnet_array(g_base, T_target_from_frame=T_cam_from_base)


def test_graspnet_reader_anchors_on_foreign_depths():
    # a GraspNet-style row with depth 0.02 (not the Panda's 0.0088)
    row = np.zeros(17)
    row[:4] = [0.7, 0.03, 0.02, 0.02]
    row[4:13] = ex.GRASPNET_FROM_CANONICAL.reshape(9)  # canonical identity rotation
    row[13:16] = [0.0, 0.0, 0.5]
    tips = ex.from_graspnet_array(row[None], "camera", anchor="fingertips").grasps
    np.testing.assert_allclose(tips.translations[0], [0.0, 0.0, 0.5 + 0.02 - 0.1122], atol=1e-15)
    centre = ex.from_graspnet_array(row[None], "camera", anchor="center").grasps
    np.testing.assert_allclose(centre.centers()[0], [0.0, 0.0, 0.5], atol=1e-15)


def test_graspnet_rejects_bad_arrays():
    a = ex.to_graspnet_array(_grasps(4, frame="camera"))
    with pytest.raises(ShapeError):
        ex.from_graspnet_array(a[:, :16], "camera")
    bad = a.copy()
    bad[1, 5] = np.nan
    with pytest.raises(NonFiniteError):
        ex.from_graspnet_array(bad, "camera")
    bad = a.copy()
    bad[2, 4:13] *= 1.01
    with pytest.raises(NotARotationError, match="columns 4:13"):
        ex.from_graspnet_array(bad, "camera")
    bad = a.copy()
    bad[0, 1] = 0.09  # wider than the Panda opens
    with pytest.raises(WidthError):
        ex.from_graspnet_array(bad, "camera")
    bad = a.copy()
    bad[3, 16] = 1.5
    with pytest.raises(FieldError, match="object_id"):
        ex.from_graspnet_array(bad, "camera")
    with pytest.raises(FieldError, match="scores"):
        ex.to_graspnet_array(_grasps(3).with_scores(None))


def test_graspnet_loose_rotation_tolerance_projects_onto_so3():
    a = ex.to_graspnet_array(_grasps(5, frame="camera"))
    noisy = a.copy()
    noisy[:, 4:13] += 1e-6
    with pytest.raises(NotARotationError):
        ex.from_graspnet_array(noisy, "camera")
    g = ex.from_graspnet_array(noisy, "camera", rotation_atol=1e-4).grasps
    ref = ex.from_graspnet_array(a, "camera").grasps
    assert grasp_pose_errors(g, ref, symmetric=False)[1].max() < 1e-5


def test_graspnet_npy_file_round_trip(tmp_path):
    g = _grasps(frame="camera")
    path = ex.save_graspnet(tmp_path / "g.npy", g)
    _only_file(tmp_path, "g.npy")
    raw = np.load(path)
    assert raw.shape == (len(g), 17)
    back = ex.load_graspnet(path, "camera")
    assert grasp_pose_errors(back.grasps, g, symmetric=False)[0].max() < 1e-12


# ------------------------------------------------------------------------------ npz / JSON
def test_npz_round_trip_is_exact(tmp_path):
    gripper = ParallelJawGripper(name="wide", max_width=0.1, palm_length=0.25)
    g = _grasps()
    g = GraspSet(g.poses, g.widths, "base", scores=g.scores, contacts=g.contacts, gripper=gripper)
    path = ex.save_grasps_npz(tmp_path / "grasps.npz", g)
    _only_file(tmp_path, "grasps.npz")
    back = ex.load_grasps_npz(path)
    for attr in ("poses", "widths", "scores", "contacts"):
        np.testing.assert_array_equal(getattr(back, attr), getattr(g, attr))
    assert back.frame == "base" and back.gripper == gripper
    with np.load(path, allow_pickle=False) as z:
        assert str(z["gripper_name"]) == "wide"


def test_npz_unscored_and_bad_files(tmp_path):
    g = GraspSet(np.eye(4)[None], np.array([0.02]), "camera")
    back = ex.load_grasps_npz(ex.save_grasps_npz(tmp_path / "u.npz", g))
    assert back.scores is None and back.contacts is None and back.frame == "camera"
    np.savez(tmp_path / "other.npz", poses=np.eye(4)[None])
    with pytest.raises(ex.ExportFormatError, match="format"):
        ex.load_grasps_npz(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ex.ExportFormatError):
        ex.load_grasps_npz(tmp_path / "junk.npz")


def test_json_round_trip_states_frame_and_units(tmp_path):
    g = _grasps(5)
    path = ex.save_grasps_json(tmp_path / "grasps.json", g)
    _only_file(tmp_path, "grasps.json")
    doc = json.loads(path.read_text())
    assert doc["frame"] == "base" and doc["units"]["pose_translation"] == "m" and doc["units"]["width"] == "m"
    assert "+z approach" in doc["convention"] and doc["num_grasps"] == 5
    first = doc["grasps"][0]
    assert np.array(first["pose"]).shape == (4, 4) and first["width"] == g.widths[0] and first["score"] == g.scores[0]
    back = ex.load_grasps_json(path)
    for attr in ("poses", "widths", "scores", "contacts"):
        np.testing.assert_array_equal(getattr(back, attr), getattr(g, attr))  # JSON floats round-trip exactly
    assert back.gripper == PANDA


def test_json_rejects_bad_documents(tmp_path):
    doc = ex.grasps_to_json_dict(_grasps(2))
    with pytest.raises(ex.ExportFormatError, match="format"):
        ex.grasps_from_json_dict({**doc, "format_version": 2})
    broken = json.loads(json.dumps(doc))
    broken["grasps"][1]["score"] = None
    with pytest.raises(ex.ExportFormatError, match="mix"):
        ex.grasps_from_json_dict(broken)
    broken = json.loads(json.dumps(doc))
    broken["grasps"][0]["pose"] = [[1, 0, 0], [0, 1, 0]]
    with pytest.raises(ShapeError):
        ex.grasps_from_json_dict(broken)
    broken = json.loads(json.dumps(doc))
    broken["grasps"][0]["extra"] = 1
    with pytest.raises(ex.ExportFormatError, match="keys"):
        ex.grasps_from_json_dict(broken)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ex.ExportFormatError, match="invalid JSON"):
        ex.load_grasps_json(tmp_path / "bad.json")


# ------------------------------------------------------------------------------ ACRONYM
def test_acronym_export_keys_and_identity_mapping(tmp_path):
    g = _grasps(6)
    success = np.array([1, 0, 1, 1, 0, 0], dtype=bool)
    path = ex.save_acronym(tmp_path / "a.npz", g, success=success, object_file="meshes/mug.obj", object_scale=0.5)
    _only_file(tmp_path, "a.npz")
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)
        transforms = z["grasps/transforms"]
        assert z["grasps/qualities/flex/object_in_gripper"].tolist() == success.astype(int).tolist()
        assert str(z["object/file"]) == "meshes/mug.obj" and float(z["object/scale"]) == 0.5
        assert str(z["graspkit/frame"]) == "base"
    assert set(ex.ACRONYM_KEYS.values()) == keys
    np.testing.assert_array_equal(transforms, g.poses)  # ACRONYM's Panda frame is the canonical frame
    back, info = ex.load_acronym(path)
    np.testing.assert_array_equal(back.poses, g.poses)
    np.testing.assert_array_equal(back.widths, g.widths)
    np.testing.assert_array_equal(back.scores, g.scores)
    assert info["success"].tolist() == success.astype(int).tolist() and info["object_scale"] == 0.5


def test_acronym_object_frame_and_acronym_native_arrays():
    g = _grasps(4)
    T_obj_from_base = se3.pose_inverse(
        se3.pose_from_rotmat_translation(
            se3.rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(0.3)), np.array([0.1, 0.0, 0.02])
        )
    )
    arrays = ex.to_acronym_arrays(g, T_target_from_frame=T_obj_from_base, target_frame="object")
    np.testing.assert_allclose(arrays["grasps/transforms"], T_obj_from_base @ g.poses, atol=1e-15)
    # a file of ACRONYM's own (transforms + success only): frame "object", widths = full opening
    native = {"grasps/transforms": arrays["grasps/transforms"], "grasps/qualities/flex/object_in_gripper": np.ones(4)}
    back, _ = ex.from_acronym_arrays(native)
    assert back.frame == "object" and np.all(back.widths == PANDA.max_width) and back.scores is None
    with pytest.raises(FieldError, match="success"):
        ex.to_acronym_arrays(g, success=np.array([0, 1, 2, 1]))
    with pytest.raises(ex.ExportFormatError, match="transforms"):
        ex.from_acronym_arrays({"grasps/widths": np.ones(2)})


def test_acronym_hdf5_needs_h5py(tmp_path):
    try:
        import h5py  # noqa: F401
    except ImportError:
        with pytest.raises(ex.ExportFormatError, match="h5py"):
            ex.save_acronym(tmp_path / "a.h5", _grasps(2))
        assert not any(tmp_path.iterdir())
        return
    g = _grasps(3)
    back, _ = ex.load_acronym(ex.save_acronym(tmp_path / "a.h5", g))
    np.testing.assert_array_equal(back.poses, g.poses)

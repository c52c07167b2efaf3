"""Tests of the on-disk scene format (graspkit.data.format): round trip, atomicity, validation.

Scenes are synthetic: :func:`graspkit.testing.synthetic_scene_data` (a box or several on a table
seen by analytic ray casting against the table plane, grasps from graspkit.testing).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import re
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import graspkit.data.format as fmt
import graspkit.data.format.writer as writer
from graspkit.core.errors import ConfigError, GraspkitError
from graspkit.testing import synthetic_scene_data


# ------------------------------------------------------------------------------------------ helpers
@pytest.fixture(scope="module")
def scene_data() -> fmt.SceneData:
    return synthetic_scene_data(0, n_views=2, n_objects=2, layout="clutter")


@pytest.fixture
def written(tmp_path, scene_data) -> Path:
    return fmt.write_scene(tmp_path / "ds", 42, scene_data)


def _edit_manifest(scene_dir: Path, edit, *, restamp: bool = True) -> None:
    """Edit manifest.json; ``restamp`` rewrites manifest.digest.json to match (as a buggy writer
    would), so that the manifest's own checks, not its digest, must catch the problem."""
    path = scene_dir / "manifest.json"
    d = json.loads(path.read_text())
    edit(d)
    path.write_text(json.dumps(d))
    if restamp:
        _restamp(scene_dir)


def _restamp(scene_dir: Path) -> None:
    """Make manifest.digest.json match the manifest's bytes and the files' sizes as they are now."""
    digest, path = scene_dir / fmt.MANIFEST_DIGEST_FILE, scene_dir / "manifest.json"
    if not digest.exists():
        return
    doc = json.loads(digest.read_text())
    doc["manifest_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    for rel in doc["sizes"]:
        if (scene_dir / rel).is_file():
            doc["sizes"][rel] = (scene_dir / rel).stat().st_size
    digest.write_text(json.dumps(doc))


def _entries(root: Path) -> list[Path]:
    """What a dataset root holds besides its lock files."""
    return sorted(p for p in root.iterdir() if p.name != ".locks")


def _replace_npz(scene_dir: Path, rel: str, **changes) -> None:
    """Rewrite an .npz of the scene with some arrays changed (None deletes) and fix its checksum,
    so that the reader's array checks, not the checksum, must catch the problem."""
    path = scene_dir / rel
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    path.write_bytes(buf.getvalue())
    _edit_manifest(scene_dir, lambda d: d["files"].__setitem__(rel, hashlib.sha256(buf.getvalue()).hexdigest()))


def _temporaries(root: Path) -> list[Path]:
    return sorted(p for p in root.iterdir() if p.name.startswith(".scene_"))


# ------------------------------------------------------------------------------------------ round trip
class TestRoundTrip:
    def test_layout_on_disk(self, written):
        assert written.name == "scene_000042"
        files = sorted(p.relative_to(written).as_posix() for p in written.rglob("*") if p.is_file())
        assert files == [
            "grasps.npz",
            "manifest.digest.json",
            "manifest.json",
            "objects/obj_00.ply",
            "objects/obj_01.ply",
            "view_000/geometry.npz",
            "view_000/keypoints.npz",
            "view_000/rgb.png",
            "view_001/geometry.npz",
            "view_001/keypoints.npz",
            "view_001/rgb.png",
        ]
        assert _temporaries(written.parent) == []
        manifest = json.loads((written / "manifest.json").read_text())
        # files covers every file but the manifest, with the right sha256
        assert sorted(manifest["files"]) == [f for f in files if f not in ("manifest.json", "manifest.digest.json")]
        for rel, digest in manifest["files"].items():
            assert hashlib.sha256((written / rel).read_bytes()).hexdigest() == digest
        assert set(manifest) == {
            "format", "format_version", "scene_id", "seed", "object_split", "style", "layout", "intrinsics",
            "gripper", "platform_normal", "objects", "views", "render", "generator", "files",
        }  # fmt: skip
        assert manifest["format"] == "graspkit-scene" and manifest["format_version"] == 2
        assert manifest["scene_id"] == 42
        assert manifest["generator"]["graspkit_version"]

    def test_npz_contents_are_the_documented_dtypes(self, written):
        with np.load(written / "grasps.npz") as z:
            assert {k: (z[k].dtype.str, z[k].shape[1:]) for k in z.files} == {
                "poses": ("<f8", (4, 4)),
                "widths": ("<f8", ()),
                "contacts": ("<f8", (2, 3)),
                "object_index": ("<i4", ()),
                "collision_free": ("|b1", ()),
                "trial_outcome": ("|i1", ()),
            }
        with np.load(written / "view_000/geometry.npz") as z:
            assert {k: (z[k].dtype.str, z[k].shape) for k in z.files} == {
                "depth": ("<f4", (48, 64)),
                "normals": ("<f4", (48, 64, 3)),
                "sensor_depth": ("<f4", (48, 64)),
                "instance": ("<i2", (48, 64)),
            }
        with np.load(written / "view_000/keypoints.npz") as z:
            assert {k: (z[k].dtype.str, z[k].shape[1:]) for k in z.files} == {
                "pixels": ("<f4", (2,)),
                "grasp_index": ("<i8", ()),
                "poses_cam": ("<f8", (4, 4)),
                "widths": ("<f8", ()),
                "distance": ("<f4", ()),
                "valid": ("|b1", ()),
            }

    def test_manifest_equal(self, written, scene_data):
        scene = fmt.load_scene(written)
        m = scene.manifest
        assert (m.scene_id, m.seed, m.object_split, m.layout) == (42, 0, "familiar", "clutter")
        assert m.style == scene_data.style
        assert m.intrinsics == scene_data.intrinsics
        assert m.gripper == scene_data.gripper
        assert m.platform_normal == (0.0, 0.0, 1.0)
        assert m.render == {"spp": 16, "variant": "scalar_rgb", "max_depth": 8}
        assert m.generator.config == {"n_views": 2, "seed": 0}
        for rec, obj in zip(m.objects, scene_data.objects):
            assert (rec.name, rec.family, rec.material, rec.split) == (
                obj.model.name,
                obj.model.family,
                obj.model.material,
                obj.model.split,
            )
            assert np.array_equal(np.array(rec.T_world_from_obj), obj.T_world_from_obj)  # JSON floats are exact
            assert rec.color == obj.model.color and rec.params == obj.model.params
        for rec, v in zip(m.views, scene_data.views):
            assert np.array_equal(np.array(rec.T_world_from_cam), v.T_world_from_cam)

    def test_arrays_equal(self, written, scene_data):
        scene = fmt.load_scene(written)
        g = scene.grasp_labels()
        for k, a in scene_data.grasps.arrays().items():
            b = getattr(g, k)
            assert b.dtype == a.dtype and np.array_equal(a, b), k
        gs = scene.grasps()
        assert gs.frame == "base" and gs.gripper == scene_data.gripper
        assert np.array_equal(gs.poses, scene_data.grasps.poses)
        assert np.array_equal(gs.contacts, scene_data.grasps.contacts)
        for i, vd in enumerate(scene_data.views):
            v = scene.view(i)
            assert v.index == i and v.intrinsics == scene_data.intrinsics
            assert np.array_equal(v.T_base_from_cam, vd.T_world_from_cam)
            assert np.array_equal(v.rgb, vd.rgb) and v.rgb.dtype == np.uint8
            for k, a in vd.geometry_arrays("x").items():
                assert np.array_equal(getattr(v, k), a), k
            for k, a in vd.keypoints.arrays().items():
                b = getattr(v.keypoints, k)
                assert b.dtype == a.dtype and np.array_equal(a, b), k

    def test_objects(self, written, scene_data):
        scene = fmt.load_scene(written)
        assert len(scene.objects) == 2
        for got, want in zip(scene.objects, scene_data.objects):
            # PLY stores float32 vertex positions
            assert np.array_equal(got.mesh.vertices, want.mesh.vertices.astype(np.float32).astype(np.float64))
            assert np.array_equal(got.mesh.faces, want.mesh.faces)
            assert np.array_equal(got.T_world_from_obj, want.T_world_from_obj)
            assert got.material == want.material and got.model.split == want.model.split
            assert np.allclose(got.world_mesh().bounds, want.world_mesh().bounds, atol=1e-7)

    def test_view_derived_quantities(self, written, scene_data):
        scene = fmt.load_scene(written)
        v = scene.view(1)
        gi = v.keypoints.grasp_index
        oi = scene_data.grasps.object_index[gi]
        assert np.array_equal(v.object_index, oi)
        materials = [scene_data.objects[k].material for k in oi]
        assert [fmt.MATERIAL_CLASSES[m] for m in v.material_index] == materials
        kg = v.keypoint_grasps()
        assert kg.frame == "camera" and len(kg) == len(v.keypoints)
        # P1 (contacts[:, 0]) is the visible contact: nearer to the camera than P2 by construction
        assert np.all(kg.contacts[:, 0, 2] <= kg.contacts[:, 1, 2])
        back = kg.transformed(v.T_base_from_cam, "base")
        ref = scene.grasps().subset(gi)
        dt, dr, dw = (np.max(e) for e in __import__("graspkit").grasp_pose_errors(back, ref, symmetric=True))
        assert dt < 1e-12 and dr < 1e-7 and dw == 0.0
        assert np.array_equal(v.normal_valid, v.depth > 0)  # the synthetic scene has normals where depth

    def test_material_classes_pinned(self):
        # item["material"] and View.material_index index this exact order (part of the format)
        assert fmt.MATERIAL_CLASSES == ("normal", "reflective", "transparent")

    def test_write_existing_raises_or_is_skipped(self, written, scene_data):
        before = {p: p.read_bytes() for p in written.rglob("*") if p.is_file()}
        with pytest.raises(fmt.SceneExistsError, match=r"scene_000042.*exists"):
            fmt.write_scene(written.parent, 42, scene_data)
        assert isinstance(fmt.SceneExistsError("x"), FileExistsError)
        assert fmt.write_scene(written.parent, 42, scene_data, exist_ok=True) == written
        assert {p: p.read_bytes() for p in written.rglob("*") if p.is_file()} == before
        assert _temporaries(written.parent) == []

    def test_writer_converts_dtypes(self, tmp_path, scene_data):
        g, v0 = scene_data.grasps, scene_data.views[0]
        loose = replace(
            scene_data,
            grasps=replace(g, object_index=g.object_index.astype(np.int64)),
            views=[
                replace(
                    v0,
                    depth=v0.depth.astype(np.float64),
                    instance=v0.instance.astype(np.int64),
                    keypoints=replace(v0.keypoints, pixels=v0.keypoints.pixels.astype(np.float64)),
                )
            ],
        )
        scene = fmt.load_scene(fmt.write_scene(tmp_path, 1, loose))
        assert scene.grasp_labels().object_index.dtype == np.int32
        view = scene.view(0)
        assert view.depth.dtype == np.float32 and view.instance.dtype == np.int16
        assert np.array_equal(view.keypoints.pixels, v0.keypoints.pixels)
        with pytest.raises(fmt.SceneFormatError, match="object_index: values outside the range of int32"):
            fmt.write_scene(
                tmp_path,
                2,
                replace(scene_data, grasps=replace(g, object_index=g.object_index.astype(np.int64) + 2**40)),
            )
        with pytest.raises(fmt.SceneFormatError, match="collision_free: expected a bool array"):
            fmt.write_scene(tmp_path, 2, replace(scene_data, grasps=replace(g, collision_free=g.collision_free * 1)))

    def test_single_object_scene_and_verify_files(self, tmp_path):
        path = fmt.write_scene(tmp_path, 0, synthetic_scene_data(3, n_views=1))
        scene = fmt.load_scene(path)
        scene.verify_files()
        assert scene.num_views == 1 and scene.manifest.layout == "single"
        assert fmt.scene_is_complete(tmp_path, 0)


# ------------------------------------------------------------------------------------------ atomicity
def _failing_npz(monkeypatch, fail_at: int, exc: BaseException):
    calls = []
    real = writer.atomic_save_npz

    def flaky(path, **arrays):
        calls.append(path)
        if len(calls) == fail_at:
            raise exc
        return real(path, **arrays)

    monkeypatch.setattr(writer, "atomic_save_npz", flaky)
    return calls


class TestAtomicity:
    def test_exception_midway_leaves_nothing(self, tmp_path, scene_data, monkeypatch):
        calls = _failing_npz(monkeypatch, 3, OSError("disk full"))
        with pytest.raises(OSError, match="disk full"):
            fmt.write_scene(tmp_path, 7, scene_data)
        assert len(calls) == 3  # grasps.npz and view 0's geometry were written, then it failed
        assert _entries(tmp_path) == []
        assert not fmt.scene_is_complete(tmp_path, 7)

    def test_crash_leaves_only_a_temporary(self, tmp_path, scene_data, monkeypatch):
        # a crash: the failure happens and nothing after it runs (no clean-up either)
        monkeypatch.setattr(writer, "_discard_temporary", lambda tmp: None)
        _failing_npz(monkeypatch, 3, RuntimeError("killed"))
        with pytest.raises(RuntimeError, match="killed"):
            fmt.write_scene(tmp_path, 7, scene_data)
        (tmp,) = _temporaries(tmp_path)
        assert tmp.name.startswith(f".scene_000007.tmp-{os.getpid()}-")
        assert (tmp / "grasps.npz").is_file() and not (tmp / "manifest.json").exists()
        assert not (tmp_path / "scene_000007").exists()
        assert not fmt.scene_is_complete(tmp_path, 7)
        assert fmt.list_scenes(tmp_path) == []
        monkeypatch.undo()
        assert fmt.clean_stale_temporaries(tmp_path, older_than_s=3600) == []  # too fresh: kept
        assert fmt.clean_stale_temporaries(tmp_path) == [tmp]
        assert _entries(tmp_path) == []
        path = fmt.write_scene(tmp_path, 7, scene_data)
        assert fmt.scene_is_complete(tmp_path, 7) and fmt.list_scenes(tmp_path) == [path]
        fmt.load_scene(path).verify_files()

    def test_hard_crash_in_a_subprocess(self, tmp_path, scene_data):
        """The process dies (os._exit) while writing: no scene folder, a temporary remains."""
        pkl = tmp_path / "scene.pkl"
        pkl.write_bytes(pickle.dumps(scene_data))
        root = tmp_path / "ds"
        code = textwrap.dedent(
            """
            import os, pickle, sys
            import graspkit.data.format as fmt
            import graspkit.data.format.writer as writer
            scene = pickle.loads(open(sys.argv[1], "rb").read())
            real, calls = writer.atomic_save_npz, []
            def dying(path, **arrays):
                calls.append(path)
                if len(calls) == 2:
                    os._exit(17)
                return real(path, **arrays)
            writer.atomic_save_npz = dying
            fmt.write_scene(sys.argv[2], 3, scene)
            """
        )
        proc = subprocess.run([sys.executable, "-c", code, str(pkl), str(root)], capture_output=True, timeout=120)
        assert proc.returncode == 17, proc.stderr.decode()
        (tmp,) = _temporaries(root)
        assert not (root / "scene_000003").exists() and not fmt.scene_is_complete(root, 3)
        assert fmt.clean_stale_temporaries(root) == [tmp]
        fmt.write_scene(root, 3, scene_data)
        assert fmt.scene_is_complete(root, 3)

    def test_invalid_input_writes_nothing(self, tmp_path, scene_data):
        v0 = scene_data.views[0]
        bad_views = [
            (replace(v0, rgb=v0.rgb.astype(np.float32) / 255), r"views\[0\]\.rgb: expected dtype uint8"),
            (replace(v0, depth=v0.depth[:-1]), r"views\[0\]\.geometry: depth: expected shape \(48, 64\)"),
            (replace(v0, instance=np.full_like(v0.instance, 5)), r"instance: ids must lie in \[-1, 2\]"),
            (
                replace(v0, keypoints=replace(v0.keypoints, grasp_index=v0.keypoints.grasp_index + 100)),
                r"keypoints: grasp_index: must lie in \[0, 10\)",
            ),
            (
                replace(v0, keypoints=replace(v0.keypoints, poses_cam=v0.keypoints.poses_cam[::-1].copy())),
                "poses_cam: not T_cam_from_world",
            ),
            (replace(v0, normals=v0.normals * 2), "normals: .* neither unit nor zero"),
        ]
        for view, match in bad_views:
            with pytest.raises(fmt.SceneFormatError, match=match):
                fmt.write_scene(tmp_path, 1, replace(scene_data, views=[view]))
        with pytest.raises(fmt.SceneFormatError, match="layout 'single' needs exactly one object"):
            fmt.write_scene(tmp_path, 1, replace(scene_data, layout="single"))
        with pytest.raises(fmt.SceneFormatError, match="not JSON-serialisable"):
            fmt.write_scene(tmp_path, 1, replace(scene_data, render={"x": object()}))
        with pytest.raises(fmt.SceneFormatError, match="scene_id"):
            fmt.write_scene(tmp_path, -1, scene_data)
        assert _entries(tmp_path) == []


# ------------------------------------------------------------------------------------------ reader errors
class TestReaderErrors:
    def test_checksum_corruption_names_the_file(self, written):
        path = written / "view_001" / "geometry.npz"
        data = bytearray(path.read_bytes())
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
        scene = fmt.load_scene(written)  # lazy: the manifest and the file list are fine
        scene.view(0)
        with pytest.raises(fmt.SceneFormatError, match=r"view_001/geometry\.npz: checksum mismatch"):
            scene.view(1)
        with pytest.raises(fmt.SceneFormatError, match=r"view_001/geometry\.npz: checksum mismatch"):
            fmt.load_scene(written, verify=False).verify_files()
        with pytest.raises(fmt.SceneFormatError, match=r"view_001/geometry\.npz"):  # undetected -> still typed
            fmt.load_scene(written, verify=False).view(1)
        err = fmt.SceneFormatError("x")
        assert isinstance(err, GraspkitError) and isinstance(err, ValueError)

    def test_truncated_npz(self, written):
        path = written / "view_000" / "keypoints.npz"
        path.write_bytes(path.read_bytes()[:-40])
        with pytest.raises(fmt.SceneFormatError, match=r"view_000/keypoints\.npz: checksum mismatch"):
            fmt.load_scene(written).view(0)
        with pytest.raises(fmt.SceneFormatError, match=r"view_000/keypoints\.npz: unreadable \.npz"):
            fmt.load_scene(written, verify=False).view(0)

    def test_missing_file(self, written):
        (written / "view_000" / "rgb.png").unlink()
        with pytest.raises(fmt.SceneFormatError, match=r"view_000/rgb\.png: missing \(listed in manifest\.json"):
            fmt.load_scene(written)
        assert not fmt.scene_is_complete(written.parent, 42)

    def test_missing_manifest_and_folder(self, written, tmp_path):
        (written / "manifest.json").unlink()
        with pytest.raises(fmt.SceneFormatError, match=r"manifest\.json: missing"):
            fmt.load_scene(written)
        assert not fmt.scene_is_complete(written.parent, 42)
        with pytest.raises(fmt.SceneFormatError, match="no such scene folder"):
            fmt.load_scene(tmp_path / "nope")

    def test_wrong_version_and_format(self, written):
        _edit_manifest(written, lambda d: d.__setitem__("format_version", 3))
        with pytest.raises(fmt.SceneFormatError, match=r"manifest\.json: format_version: unknown version 3.*\[1, 2\]"):
            fmt.load_scene(written)
        _edit_manifest(written, lambda d: d.update(format_version=2, format="other"))
        with pytest.raises(fmt.SceneFormatError, match=r"manifest\.json: format: expected 'graspkit-scene'"):
            fmt.load_scene(written)

    def test_bad_manifest_keys_are_listed(self, written):
        def edit(d):
            d["extra_key"] = 1
            d["objects"][1]["material"] = "glass"
            del d["views"][0]["rgb"]

        _edit_manifest(written, edit)
        with pytest.raises(fmt.SceneFormatError) as info:
            fmt.load_scene(written)
        msg = str(info.value)
        assert "manifest.json: 3 validation error(s)" in msg
        assert "extra_key: Extra inputs are not permitted" in msg
        assert "objects.1.material: Input should be 'normal', 'reflective' or 'transparent'" in msg
        assert "views.0.rgb: Field required" in msg

    @pytest.mark.parametrize(
        ("edit", "match"),
        [
            (lambda d: d.__setitem__("seed", "5"), r"seed: Input should be a valid integer"),  # strict types
            (lambda d: d["views"][1]["T_world_from_cam"][0].__setitem__(0, 2.0), r"views\.1\.T_world_from_cam"),
            (lambda d: d["views"][1].__setitem__("index", 0), r"views\.1\.index: must equal its position 1"),
            (lambda d: d.__setitem__("platform_normal", [0, 0, 2]), r"platform_normal: .*unit vector"),
            (lambda d: d["files"].pop("grasps.npz"), r"no checksum for referenced file\(s\) \['grasps\.npz'\]"),
            (lambda d: d["objects"][0].__setitem__("mesh", "../x.ply"), r"objects\.0\.mesh: .*relative POSIX path"),
            (lambda d: d["intrinsics"].__setitem__("fx", -1.0), r"intrinsics: .*CameraIntrinsics: fx: "),
            (lambda d: d["intrinsics"].__setitem__("cx", float("nan")), r"intrinsics: .*CameraIntrinsics: cx: "),  # NaN
            (lambda d: d["objects"][0]["color"].__setitem__(0, float("inf")), r"objects\.0\.color\.0"),
            (lambda d: d["intrinsics"].__setitem__("cx", float("nan")), r"intrinsics: .*CameraIntrinsics: cx: "),  # NaN
            (lambda d: d["objects"][0]["color"].__setitem__(0, float("inf")), r"objects\.0\.color\.0"),
            (lambda d: d.__setitem__("scene_id", 43), r"scene_id: 43 does not match the folder name 'scene_000042'"),
        ],
    )
    def test_bad_manifest_values(self, written, edit, match):
        _edit_manifest(written, edit)
        with pytest.raises(fmt.SceneFormatError, match=match):
            fmt.load_scene(written)

    def test_invalid_json_and_nan(self, written):
        path = written / "manifest.json"
        text = path.read_text()
        path.write_text(text.replace('"seed": 0', '"seed": NaN'))
        _restamp(written)
        with pytest.raises(fmt.SceneFormatError, match=r"manifest\.json: .*seed"):
            fmt.load_scene(written)
        path.write_text(text[:-30])
        _restamp(written)
        with pytest.raises(fmt.SceneFormatError, match=r"manifest\.json: invalid JSON"):
            fmt.load_scene(written)

    @pytest.mark.parametrize(
        ("rel", "changes", "match"),
        [
            ("view_000/geometry.npz", {"depth": np.zeros((48, 63), np.float32)}, r"depth: expected shape \(48, 64\)"),
            ("view_000/geometry.npz", {"instance": np.zeros((48, 64), np.int32)}, "instance: expected dtype int16"),
            ("view_000/geometry.npz", {"sensor_depth": None}, r"missing \['sensor_depth'\]"),
            ("view_000/geometry.npz", {"extra": np.zeros(3)}, r"unexpected \['extra'\]"),
            ("view_000/keypoints.npz", {"grasp_index": np.full(2, 99, np.int64)}, r"grasp_index: expected shape"),
            ("view_001/keypoints.npz", {"distance": np.zeros(1, np.float32)}, r"distance: expected shape"),
            ("grasps.npz", {"object_index": np.full(10, 5, np.int32)}, r"object_index: must lie in \[0, 2\)"),
            ("grasps.npz", {"widths": np.full(10, 0.2)}, r"widths: above the 'panda' gripper's maximum 0\.08 m"),
        ],
    )
    def test_inconsistent_arrays(self, written, rel, changes, match):
        _replace_npz(written, rel, **changes)
        scene = fmt.load_scene(written)
        with pytest.raises(fmt.SceneFormatError, match=re.escape(rel) + ".*" + match):
            scene.grasp_labels() if rel == "grasps.npz" else scene.view(int(rel[7]))

    def test_keypoint_index_out_of_range(self, written):
        with np.load(written / "view_000/keypoints.npz") as z:
            gi = z["grasp_index"].copy()
        gi[-1] = 10  # G = 10
        _replace_npz(written, "view_000/keypoints.npz", grasp_index=gi)
        with pytest.raises(fmt.SceneFormatError, match=r"keypoints\.npz: grasp_index: must lie in \[0, 10\)"):
            fmt.load_scene(written).view(0)

    def test_rgb_of_the_wrong_size(self, written):
        from PIL import Image

        buf = io.BytesIO()
        Image.new("RGB", (10, 10)).save(buf, format="PNG")
        (written / "view_000/rgb.png").write_bytes(buf.getvalue())
        digest = hashlib.sha256(buf.getvalue()).hexdigest()
        _edit_manifest(written, lambda d: d["files"].__setitem__("view_000/rgb.png", digest))
        with pytest.raises(fmt.SceneFormatError, match=r"rgb\.png: expected shape \(48, 64, 3\), got \(10, 10, 3\)"):
            fmt.load_scene(written).view(0)
        with pytest.raises(IndexError, match="view 5 out of range"):
            fmt.load_scene(written).view(5)


# ------------------------------------------------------------------------------------------ listing
class TestListing:
    def test_list_scenes_filters_and_order(self, tmp_path):
        specs = {
            10: {"object_split": "familiar", "style_split": "seen", "layout": "single", "n_objects": 1},
            2: {"object_split": "unfamiliar", "style_split": "seen", "layout": "clutter", "n_objects": 2},
            7: {"object_split": "familiar", "style_split": "unseen", "layout": "clutter", "n_objects": 3},
            1000000: {"object_split": "unfamiliar", "style_split": "unseen", "layout": "single", "n_objects": 1},
        }
        for sid, kw in specs.items():
            fmt.write_scene(tmp_path, sid, synthetic_scene_data(sid, height=12, width=16, n_views=1, n_grasps=6, **kw))
        (tmp_path / ".scene_000099.tmp-1-abcd").mkdir()  # a stale temporary
        (tmp_path / "notes.txt").write_text("not a scene")
        (tmp_path / "scene_abc").mkdir()

        def ids(**kw):
            return [int(p.name[6:]) for p in fmt.list_scenes(tmp_path, **kw)]

        assert ids() == [2, 7, 10, 1000000]
        assert ids(object_split="familiar") == [7, 10]
        assert ids(style_split="unseen") == [7, 1000000]
        assert ids(layout="clutter") == [2, 7]
        assert ids(object_split="unfamiliar", layout="single") == [1000000]
        assert ids(object_split="familiar", style_split="seen", layout="clutter") == []
        with pytest.raises(ConfigError, match="object_split: expected one of"):
            fmt.list_scenes(tmp_path, object_split="familar")
        with pytest.raises(fmt.SceneFormatError, match="not a directory"):
            fmt.list_scenes(tmp_path / "missing")
        assert fmt.scene_path(tmp_path, 7) == tmp_path / "scene_000007"
        assert fmt.clean_stale_temporaries(tmp_path) == [tmp_path / ".scene_000099.tmp-1-abcd"]


# ------------------------------------------------------------------------------------------ version 2: physics labels
def _with_outcomes(scene_data: fmt.SceneData) -> fmt.SceneData:
    """The scene with a trial outcome on every collision-free grasp (codes cycling 0..6)."""
    g = scene_data.grasps
    outcome = np.full(len(g), fmt.NOT_EXECUTED, dtype=np.int8)
    free = np.flatnonzero(g.collision_free)
    outcome[free] = np.arange(free.size) % len(fmt.TRIAL_OUTCOMES)
    return replace(scene_data, grasps=fmt.SceneGrasps.from_arrays(**{**g.arrays(), "trial_outcome": outcome}))


class TestVersion2:
    def test_trial_outcome_round_trip(self, tmp_path, scene_data):
        data = _with_outcomes(scene_data)
        labels = fmt.load_scene(fmt.write_scene(tmp_path / "ds", 7, data)).grasp_labels()
        np.testing.assert_array_equal(labels.trial_outcome, data.grasps.trial_outcome)
        assert labels.trial_outcome.dtype == np.int8
        np.testing.assert_array_equal(labels.verified, data.grasps.trial_outcome == 0)
        np.testing.assert_array_equal(labels.executed, labels.collision_free)

    def test_default_outcome_is_not_executed(self, scene_data):
        g = scene_data.grasps
        fresh = fmt.SceneGrasps.from_arrays(**{k: v for k, v in g.arrays().items() if k != "trial_outcome"})
        assert fresh.trial_outcome.dtype == np.int8 and (fresh.trial_outcome == -1).all()
        assert not fresh.verified.any() and not fresh.executed.any()

    def test_version_1_scene_still_loads(self, tmp_path, scene_data):
        written = fmt.write_scene(tmp_path / "ds", 3, _with_outcomes(scene_data))
        _replace_npz(written, "grasps.npz", trial_outcome=None)  # what a version-1 writer stored
        _edit_manifest(written, lambda d: d.__setitem__("format_version", 1))
        scene = fmt.load_scene(written)
        assert scene.manifest.format_version == 1
        labels = scene.grasp_labels()
        assert (labels.trial_outcome == fmt.NOT_EXECUTED).all() and not labels.verified.any()
        np.testing.assert_array_equal(labels.poses, scene_data.grasps.poses)
        scene.view(0)  # the keypoints still validate against the grasps

    def test_version_1_file_with_version_2_arrays_is_rejected(self, tmp_path, scene_data):
        written = fmt.write_scene(tmp_path / "ds", 3, scene_data)
        _edit_manifest(written, lambda d: d.__setitem__("format_version", 1))
        unexpected = r"grasps\.npz: expected arrays .*unexpected \['trial_outcome'\]"
        with pytest.raises(fmt.SceneFormatError, match=unexpected):
            fmt.load_scene(written).grasp_labels()

    def test_missing_outcome_in_version_2(self, written):
        _replace_npz(written, "grasps.npz", trial_outcome=None)
        with pytest.raises(fmt.SceneFormatError, match=r"grasps\.npz: expected arrays .*missing \['trial_outcome'\]"):
            fmt.load_scene(written).grasp_labels()

    @pytest.mark.parametrize("code", [-2, 7])
    def test_unknown_outcome_code(self, written, scene_data, code):
        outcome = np.full(len(scene_data.grasps), -1, dtype=np.int8)
        outcome[np.flatnonzero(scene_data.grasps.collision_free)[0]] = code
        _replace_npz(written, "grasps.npz", trial_outcome=outcome)
        with pytest.raises(fmt.SceneFormatError, match=rf"trial_outcome: codes must lie in \[-1, 7\), got {code}"):
            fmt.load_scene(written).grasp_labels()

    def test_outcome_of_a_colliding_grasp_is_rejected(self, written, scene_data):
        outcome = np.full(len(scene_data.grasps), -1, dtype=np.int8)
        bad = int(np.flatnonzero(~scene_data.grasps.collision_free)[0])
        outcome[bad] = 0
        _replace_npz(written, "grasps.npz", trial_outcome=outcome)
        with pytest.raises(fmt.SceneFormatError, match=rf"only collision-free grasps are executed.*grasps \[{bad}\]"):
            fmt.load_scene(written).grasp_labels()

    def test_wrong_outcome_dtype(self, written, scene_data):
        _replace_npz(written, "grasps.npz", trial_outcome=np.full(len(scene_data.grasps), -1, dtype=np.int64))
        with pytest.raises(fmt.SceneFormatError, match=r"trial_outcome"):
            fmt.load_scene(written).grasp_labels()

"""Every broken BOP input stops import-bop with a typed error naming the file and key; nothing is written."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from graspkit.bop import BopFormatError, BopMissingModelError, ImportBopConfig, import_bop
from graspkit.bop.plane import PlaneEstimateError
from graspkit.core.errors import GraspkitError

SCENE = Path("test") / "000001"


def _run(root: Path, out: Path, **kw) -> dict:
    cfg = ImportBopConfig(root=str(root), split="test", output_dir=str(out), grasps={"n_samples": 20}, progress=False,
                          **kw)  # fmt: skip
    return import_bop(cfg)


def _edit_json(path: Path, edit) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _nothing_written(out: Path) -> bool:
    return not out.exists() or not any(out.iterdir())


def _expect(root: Path, out: Path, error: type, pattern: str, **kw) -> None:
    with pytest.raises(error, match=pattern) as info:
        _run(root, out, **kw)
    assert isinstance(info.value, GraspkitError)
    assert _nothing_written(out), sorted(p.name for p in out.iterdir())


def test_missing_rgb_file(bop_copy, tmp_path):
    (bop_copy / SCENE / "rgb" / "000001.png").unlink()
    _expect(
        bop_copy, tmp_path / "o", BopFormatError, re.escape(str(bop_copy / SCENE / "rgb" / "000001.png")) + ".*missing"
    )


def test_missing_depth_file(bop_copy, tmp_path):
    (bop_copy / SCENE / "depth" / "000002.png").unlink()
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"depth/000002\.png: missing")


def test_missing_scene_gt(bop_copy, tmp_path):
    (bop_copy / SCENE / "scene_gt.json").unlink()
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"000001/scene_gt\.json: missing")


def test_invalid_json(bop_copy, tmp_path):
    (bop_copy / SCENE / "scene_camera.json").write_text("{not json")
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"scene_camera\.json: invalid JSON")


def test_pose_that_is_not_a_rotation(bop_copy, tmp_path):
    def scale(d):
        d["2"][1]["cam_R_m2c"] = (1.1 * np.asarray(d["2"][1]["cam_R_m2c"])).tolist()

    _edit_json(bop_copy / SCENE / "scene_gt.json", scale)
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"scene_gt\.json: 2\[1\]\.cam_R_m2c: not a rotation")


def test_reflection_is_not_a_rotation(bop_copy, tmp_path):
    def mirror(d):
        R = np.asarray(d["0"][0]["cam_R_m2c"]).reshape(3, 3)
        d["0"][0]["cam_R_m2c"] = (R * [1, 1, -1]).reshape(-1).tolist()  # det -1

    _edit_json(bop_copy / SCENE / "scene_gt.json", mirror)
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"0\[0\]\.cam_R_m2c: not a rotation")


def test_pose_with_wrong_length(bop_copy, tmp_path):
    _edit_json(bop_copy / SCENE / "scene_gt.json", lambda d: d["1"][0].update(cam_t_m2c=[1.0, 2.0]))
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"1\[0\]\.cam_t_m2c: expected a list of 3 numbers")


def test_mismatched_image_sizes(bop_copy, tmp_path):
    from PIL import Image

    path = bop_copy / SCENE / "depth" / "000000.png"
    with Image.open(path) as im:
        im.resize((64, 48)).save(path)
    _expect(
        bop_copy, tmp_path / "o", BopFormatError, r"depth/000000\.png: size 64x48 differs from 000000\.png's 128x96"
    )


def test_missing_depth_scale(bop_copy, tmp_path):
    _edit_json(bop_copy / SCENE / "scene_camera.json", lambda d: d["1"].pop("depth_scale"))
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"scene_camera\.json: 1\.depth_scale: missing")


def test_non_positive_depth_scale(bop_copy, tmp_path):
    _edit_json(bop_copy / SCENE / "scene_camera.json", lambda d: d["1"].update(depth_scale=0))
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"1\.depth_scale: expected a positive number")


def test_missing_cam_K(bop_copy, tmp_path):
    _edit_json(bop_copy / SCENE / "scene_camera.json", lambda d: d["0"].pop("cam_K"))
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"scene_camera\.json: 0\.cam_K: missing")


def test_image_listed_in_one_file_only(bop_copy, tmp_path):
    _edit_json(bop_copy / SCENE / "scene_gt.json", lambda d: d.pop("2"))
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"scene_gt\.json: 2: missing \(image 2 is listed in scene_camera")


def test_unknown_split_lists_the_folders(bop_copy, tmp_path):
    with pytest.raises(BopFormatError, match=r"val: no such split folder .*\['test'\]"):
        import_bop(ImportBopConfig(root=str(bop_copy), split="val", output_dir=str(tmp_path / "o"), progress=False))


def test_objects_missing_from_models_are_refused_by_name(bop_copy, tmp_path):
    (bop_copy / "models" / "obj_000002.ply").unlink()
    _expect(bop_copy, tmp_path / "o", BopMissingModelError,
            r"no mesh for objects shown in 3 image\(s\) \(image 000001/000000: obj_id \[2\]")  # fmt: skip


def test_skip_refuses_only_the_images_with_missing_models(bop_copy, tmp_path):
    (bop_copy / "models" / "obj_000002.ply").unlink()
    _edit_json(bop_copy / SCENE / "scene_gt.json", lambda d: [d[k].pop(1) for k in ("0", "1")])  # only image 2 shows it
    summary = _run(bop_copy, tmp_path / "o", on_missing_model="skip", plane={"method": "objects"})
    assert summary["refused"] == {"000001/000002": [2]}
    assert summary["written"] == ["000001/000000", "000001/000001"]


def test_wrong_model_units(bop_copy, tmp_path):
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"obj_000001\.ply: bounding-box diagonal 87\.75 m .*wrong units",
            model_scale=1.0)  # fmt: skip


def test_anisotropic_focal_beyond_tolerance(bop_copy, tmp_path):
    def stretch(d):
        K = d["0"]["cam_K"]
        K[4] *= 1.05

    _edit_json(bop_copy / SCENE / "scene_camera.json", stretch)
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"0\.cam_K: fx 120\.0 and fy 126\.0 differ by 5\.00%")


def test_ransac_without_a_table_fails_with_the_image(bop_copy, tmp_path):
    from PIL import Image

    for i in range(3):  # depth only on the objects: no table to fit
        path = bop_copy / SCENE / "depth" / f"{i:06d}.png"
        depth = np.asarray(Image.open(path))
        masks = [np.asarray(Image.open(bop_copy / SCENE / "mask_visib" / f"{i:06d}_{k:06d}.png")) > 0 for k in (0, 1)]
        Image.fromarray(np.where(masks[0] | masks[1], depth, 0).astype(np.uint16)).save(path)
    _expect(bop_copy, tmp_path / "o", PlaneEstimateError, r"image 000001/000000: ransac: \d+ valid depth points",
            plane={"method": "ransac"})  # fmt: skip
    # auto falls back to the plane under the objects and says so in the manifest
    from graspkit.data.format import list_scenes, load_scene

    _run(bop_copy, tmp_path / "auto", scenes=[1])
    m = load_scene(list_scenes(tmp_path / "auto")[0]).manifest
    assert m.base_frame.method == "objects" and "ransac" in m.base_frame.stats["ransac_failed"]


def test_eight_bit_depth_is_refused(bop_copy, tmp_path):
    from PIL import Image

    path = bop_copy / SCENE / "depth" / "000001.png"
    Image.fromarray(np.zeros((96, 128), np.uint8)).save(path)
    _expect(bop_copy, tmp_path / "o", BopFormatError, r"depth/000001\.png: expected a 16-bit depth PNG, got mode 'L'")

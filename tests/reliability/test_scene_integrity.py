"""The manifest is protected by its digest (finding 4) and a resumed generator repairs a damaged
finished scene, atomically (finding 2).

Scenes are synthetic (:func:`graspkit.testing.synthetic_scene_data`); ``generate_dataset`` is the
real one with only its scene synthesis replaced, so its resume checks, repair and writer run.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import graspkit.data.format as fmt
import graspkit.data.format.writer as writer
import graspkit.data.generate as gen
from graspkit.cli import main
from graspkit.testing import synthetic_scene_data


@pytest.fixture
def fast_generator(monkeypatch):
    monkeypatch.setattr(gen, "generate_scene", lambda cfg, sid, stats=None: synthetic_scene_data(sid, n_views=2))


def _cfg(root: Path, **kw) -> gen.GenerateConfig:
    return gen.GenerateConfig(output_dir=str(root), n_scenes=2, progress=False, **kw)


@pytest.fixture
def reference(tmp_path, fast_generator) -> Path:
    root = tmp_path / "reference"
    assert gen.generate_dataset(_cfg(root))["written"] == [0, 1]
    return root


def _copy(reference: Path, tmp_path: Path) -> Path:
    root = tmp_path / "damaged"
    shutil.copytree(reference, root, ignore=shutil.ignore_patterns(".locks"))
    return root


def _edit_json(path: Path, edit) -> None:
    d = json.loads(path.read_text())
    edit(d)
    path.write_text(json.dumps(d, indent=2))


# ----------------------------------------------------------------------------- the manifest digest
MANIFEST_EDITS = {
    "focal length": lambda d: d["intrinsics"].__setitem__("fx", d["intrinsics"]["fx"] * 1.01),
    "object pose": lambda d: d["objects"][0]["T_world_from_obj"][0].__setitem__(3, 0.123),
    "seed": lambda d: d.__setitem__("seed", 1234),
}


@pytest.mark.parametrize("what", sorted(MANIFEST_EDITS))
def test_an_edited_manifest_is_refused(reference, tmp_path, what, capsys):
    """Regression: editing a number in manifest.json passed load_scene, verify_files, sheet, infer."""
    root = _copy(reference, tmp_path)
    scene = fmt.scene_path(root, 0)
    _edit_json(scene / fmt.MANIFEST_FILE, MANIFEST_EDITS[what])
    match = r"manifest\.json: checksum mismatch .*manifest is corrupt or was modified"
    with pytest.raises(fmt.SceneFormatError, match=match):
        fmt.load_scene(scene)
    with pytest.raises(fmt.SceneFormatError, match=match):
        fmt.load_scene(scene, verify=False)  # the manifest digest is always checked: it is cheap
    assert "checksum mismatch" in fmt.check_scene(scene)
    for argv in (["sheet", str(scene)], ["infer", f"scene={scene}", f"output_dir={tmp_path / 'out'}"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "manifest.json: checksum mismatch" in err, argv
    assert not (tmp_path / "out" / "grasps.npz").exists()


def test_a_legacy_scene_loads_unverified_until_stamped(reference, tmp_path):
    root = _copy(reference, tmp_path)
    scene = fmt.scene_path(root, 0)
    (scene / fmt.MANIFEST_DIGEST_FILE).unlink()
    loaded = fmt.load_scene(scene)
    assert not loaded.manifest_verified
    loaded.verify_files()  # the data files still match the (unverifiable) manifest
    assert "no manifest.digest.json" in fmt.check_scene(scene)
    fmt.stamp_scene_digest(scene)
    assert fmt.load_scene(scene).manifest_verified and fmt.check_scene(scene, verify=True) is None
    # stamping takes only the manifest on trust: a data file that does not match it is refused
    other = fmt.scene_path(root, 1)
    (other / fmt.MANIFEST_DIGEST_FILE).unlink()
    (other / "grasps.npz").write_bytes((other / "grasps.npz").read_bytes()[:-3] + b"xyz")
    with pytest.raises(fmt.SceneFormatError, match=r"grasps\.npz: checksum mismatch"):
        fmt.stamp_scene_digest(other)


def test_the_bundled_sample_scene_is_protected():
    from graspkit.bundled import bundled_scene_dir

    scene = fmt.load_scene(bundled_scene_dir())
    assert scene.manifest_verified and fmt.check_scene(scene.path, verify=True) is None


def test_a_bad_digest_file_is_a_named_error(reference, tmp_path):
    root = _copy(reference, tmp_path)
    scene = fmt.scene_path(root, 0)
    (scene / fmt.MANIFEST_DIGEST_FILE).write_text("[]")
    with pytest.raises(fmt.SceneFormatError, match=r"manifest\.digest\.json: not a graspkit-scene-digest"):
        fmt.load_scene(scene)


# ----------------------------------------------------------------------------- resume repairs
def _flip_a_byte(p: Path) -> None:
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x01
    p.write_bytes(bytes(data))


DAMAGE = {
    "deleted file": (lambda s: (s / "view_001" / "rgb.png").unlink(), "view_001/rgb.png: missing"),
    "truncated file": (
        lambda s: (s / "grasps.npz").write_bytes((s / "grasps.npz").read_bytes()[:-10]),
        "grasps.npz: size",
    ),
    "edited manifest": (
        lambda s: _edit_json(s / fmt.MANIFEST_FILE, MANIFEST_EDITS["seed"]),
        "manifest.json: checksum mismatch",
    ),
    "no digest (legacy)": (lambda s: (s / fmt.MANIFEST_DIGEST_FILE).unlink(), "no manifest.digest.json"),
    "deleted manifest": (lambda s: (s / fmt.MANIFEST_FILE).unlink(), "manifest.json: missing"),
}


@pytest.mark.parametrize("what", sorted(DAMAGE))
def test_resume_repairs_a_damaged_scene(reference, tmp_path, fast_generator, what):
    """Regression: after deleting a file of a finished scene a rerun printed "wrote 1 scene(s)" and
    left it missing. Now the rerun reports it as repaired, and it is whole and byte-identical."""
    root = _copy(reference, tmp_path)
    damage, reason = DAMAGE[what]
    damage(fmt.scene_path(root, 1))
    summary = gen.generate_dataset(_cfg(root))
    assert (summary["written"], summary["repaired"], summary["skipped"]) == ([], [1], [0])
    assert reason in summary["damage"][1]
    fixed, ref = fmt.scene_path(root, 1), fmt.scene_path(reference, 1)
    assert fmt.check_scene(fixed, verify=True) is None
    manifest = fmt.load_scene(fixed).manifest
    for rel in manifest.files:
        assert (fixed / rel).read_bytes() == (ref / rel).read_bytes(), rel
    assert not [p for p in root.iterdir() if p.name.startswith(".scene_")]
    assert gen.generate_dataset(_cfg(root))["skipped"] == [0, 1]  # and now it stays finished


def test_same_size_corruption_needs_verify(reference, tmp_path, fast_generator):
    """A flipped byte keeps the size: the cheap check passes it; ``verify=true`` finds and repairs it."""
    root = _copy(reference, tmp_path)
    _flip_a_byte(fmt.scene_path(root, 0) / "view_000" / "geometry.npz")
    assert gen.generate_dataset(_cfg(root))["skipped"] == [0, 1]
    summary = gen.generate_dataset(_cfg(root, verify=True))
    assert summary["repaired"] == [0] and "geometry.npz: checksum mismatch" in summary["damage"][0]
    assert fmt.check_scene(fmt.scene_path(root, 0), verify=True) is None


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two renames"])
def test_replace_swaps_in_the_new_scene(reference, tmp_path, monkeypatch, exchange):
    root = _copy(reference, tmp_path)
    if not exchange:
        monkeypatch.setattr(writer, "_exchange", lambda a, b: False)
    scene = fmt.scene_path(root, 0)
    (scene / "grasps.npz").unlink()
    fmt.write_scene(root, 0, synthetic_scene_data(0, n_views=2), replace=True)
    assert fmt.check_scene(scene, verify=True) is None
    assert not [p for p in root.iterdir() if p.name.startswith(".scene_")]


def test_a_failed_repair_leaves_the_old_scene_and_no_temporary(reference, tmp_path, monkeypatch):
    root = _copy(reference, tmp_path)
    scene = fmt.scene_path(root, 0)
    before = sorted(p.relative_to(scene).as_posix() for p in scene.rglob("*"))
    monkeypatch.setattr(writer, "atomic_save_npz", lambda *a, **k: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError, match="disk full"):
        fmt.write_scene(root, 0, synthetic_scene_data(0, n_views=2), replace=True)
    assert sorted(p.relative_to(scene).as_posix() for p in scene.rglob("*")) == before
    assert fmt.check_scene(scene, verify=True) is None
    assert not [p for p in root.iterdir() if p.name.startswith(".scene_")]


def test_generate_prints_the_repair(reference, tmp_path, fast_generator, capsys):
    root = _copy(reference, tmp_path)
    (fmt.scene_path(root, 0) / "view_000" / "rgb.png").unlink()
    argv = ["generate", f"output_dir={root}", "n_scenes=2", "progress=false", f"hydra.run.dir={tmp_path / 'run'}"]
    assert main(argv) == 0
    assert "wrote 0 scene(s), repaired 1 damaged, skipped 1 finished" in capsys.readouterr().out
    assert fmt.check_scene(fmt.scene_path(root, 0), verify=True) is None

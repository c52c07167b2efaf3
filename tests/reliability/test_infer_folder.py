"""``graspkit infer image=<folder>``: batches, keeps going past bad images, names them at the end,
and loses none of the good images' outputs (issue 12, "under load")."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from graspkit.bundled import bundled_scene_dir
from graspkit.cli import main
from graspkit.data.format import load_scene
from graspkit.infer.app import OUTPUT_FILES, InferFolderError, infer_task


@pytest.fixture(scope="module")
def view():
    return load_scene(bundled_scene_dir()).view(0)


def _make_folder(tmp_path, view, n_good: int, bad: bool = True):
    d = tmp_path / "images"
    d.mkdir()
    for k in range(n_good):
        Image.fromarray(np.roll(view.rgb, 3 * k, axis=1)).save(d / f"good_{k}.png")
    h, w = view.rgb.shape[:2]
    if bad:
        Image.fromarray(np.full((h, w), 40000, np.uint16)).save(d / "deep_16bit.png")
        Image.fromarray(view.rgb[::2, ::2]).save(d / "half_size.png")
        (d / "broken.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
        (d / "notes.txt").write_text("not an image: ignored")
    np.save(tmp_path / "T.npy", view.T_base_from_cam)
    return d


@pytest.fixture(scope="module")
def folder_run(tmp_path_factory, view):
    """Three good images (the sample view, shifted colours), a 16-bit PNG, a half-size image, a file
    that is not an image and a text file that is ignored, run once through the bundled model
    (batches of two: good_0 + good_1, good_2 alone)."""
    from graspkit.config import compose_config

    tmp_path = tmp_path_factory.mktemp("folder")
    folder = _make_folder(tmp_path, view, 3)
    out = tmp_path / "out"
    with pytest.raises(InferFolderError) as info:
        infer_task(compose_config("infer", _args(folder, view, out)))
    return folder, out, info.value


def _args(folder, view, out, *extra):
    k = view.intrinsics
    return [
        f"image={folder}",
        f"intrinsics=[{k.fx},{k.fy},{k.cx},{k.cy},{k.width},{k.height}]",
        f"T_base_from_cam={folder.parent / 'T.npy'}",
        "checkpoint=bundled",
        "batch_size=2",
        "progress=false",
        f"output_dir={out}",
        *extra,
    ]


def test_a_folder_keeps_going_and_names_the_bad_images(folder_run):
    folder, out, error = folder_run
    failed = error.failed
    assert sorted(failed) == ["broken.jpg", "deep_16bit.png", "half_size.png"]
    assert "16-bit" in failed["deep_16bit.png"] and "not a readable image" in failed["broken.jpg"]
    assert "intrinsics are for" in failed["half_size.png"]
    msg = str(error)
    assert "3 of 6 images failed" in msg and all(name in msg for name in failed)
    summary = json.loads((out / "folder_summary.json").read_text())["images"]
    assert sorted(summary) == sorted(p.name for p in folder.iterdir() if p.suffix != ".txt")
    for k in range(3):
        entry = summary[f"good_{k}.png"]
        assert entry["status"] == "ok"
        files = {p.name for p in (out / f"good_{k}").iterdir()}
        assert files == set(OUTPUT_FILES.values())  # every output of every good image
        one = json.loads((out / f"good_{k}" / "summary.json").read_text())
        assert one["num_grasps"] == entry["num_grasps"] and one["batch_size"] == (1 if k == 2 else 2)


def test_folder_results_equal_a_single_image_run(folder_run, view, tmp_path):
    """Batching changes nothing: an image's grasps equal those of a run on that image alone."""
    from graspkit.config import compose_config

    folder, out, _ = folder_run
    args = _args(folder, view, tmp_path / "single")
    args[0] = f"image={folder / 'good_1.png'}"
    infer_task(compose_config("infer", args))
    with np.load(out / "good_1" / "grasps.npz") as a, np.load(tmp_path / "single" / "grasps.npz") as b:
        assert a["poses"].shape == b["poses"].shape
        np.testing.assert_allclose(a["poses"], b["poses"], atol=1e-5)
        np.testing.assert_allclose(a["scores"], b["scores"], atol=1e-5)


def test_a_failing_batch_is_retried_image_by_image(view, tmp_path, monkeypatch):
    """A pipeline error on one image of a batch loses no other image of that batch."""
    import graspkit.infer.app as app
    from graspkit.config import compose_config

    folder = _make_folder(tmp_path, view, 2, bad=False)
    real = app.infer

    def flaky(pipeline, inputs, **kw):
        if any(i.name == "good_1.png" for i in inputs):
            raise RuntimeError("simulated pipeline failure")
        return real(pipeline, inputs, **kw)

    monkeypatch.setattr(app, "infer", flaky)
    out = tmp_path / "out"
    with pytest.raises(InferFolderError) as info:
        infer_task(compose_config("infer", _args(folder, view, out)))
    assert info.value.failed == {"good_1.png": "RuntimeError: simulated pipeline failure"}
    assert (out / "good_0" / "grasps.npz").is_file()  # it shared the failing batch with good_1
    summary = json.loads((out / "folder_summary.json").read_text())["images"]
    assert summary["good_0.png"]["status"] == "ok" and summary["good_1.png"]["status"] == "failed"


def test_cli_reports_the_folder_in_one_line(view, tmp_path, capsys):
    folder = _make_folder(tmp_path, view, 1)
    rc = main(["infer", *_args(folder, view, tmp_path / "out"), f"hydra.run.dir={tmp_path / 'run'}"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "3 of 4 images failed" in err and "deep_16bit.png" in err
    assert (tmp_path / "out" / "good_0" / "grasps.npz").is_file()

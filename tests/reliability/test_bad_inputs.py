"""Every bad input is a named graspkit error (issue 12): a table of cases, each asserting the error
type and that the message names the input. Grows with each class of input.

Classes: non-finite or absurd camera models and points behind the camera; wrong Python types;
typo'd factory options from the API; image vs intrinsics (size, bit depth; finding 5); output
paths checked before work; CLI errors as one line.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import (
    CameraModelError,
    ConfigError,
    GraspkitError,
    InputTypeError,
    OutputPathError,
    ShapeError,
)
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import CodecContext
from graspkit.testing import random_tabletop_grasps, tabletop_context

CAM = {"fx": 500.0, "fy": 500.0, "cx": 159.5, "cy": 119.5, "width": 320, "height": 240}
EYE = np.eye(4)


def _cam(**kw) -> CameraIntrinsics:
    return CameraIntrinsics(**{**CAM, **kw})


def _grasps(**kw) -> GraspSet:
    base = {"poses": np.eye(4)[None], "widths": np.array([0.04]), "frame": "base"}
    return GraspSet(**{**base, **kw})


def _codec(name: str):
    from graspkit.registry import get_registry

    return get_registry().create("representation", name)


CTX = tabletop_context()
GOOD = random_tabletop_grasps(3, np.random.default_rng(0), CTX)

# (id, call, error type, regex the message must match: it names the input)
CASES: list[tuple[str, Callable[[], object], type[Exception], str]] = [
    # ---- camera models: non-finite, absurd, behind the camera
    ("fx nan", lambda: _cam(fx=float("nan")), CameraModelError, r"fx: "),
    ("cy inf", lambda: _cam(cy=float("inf")), CameraModelError, r"cy: must be finite"),
    ("fx zero", lambda: _cam(fx=0.0), CameraModelError, r"fx: "),
    ("fy negative", lambda: _cam(fy=-500.0), CameraModelError, r"fy: "),
    ("fov 180 from fx", lambda: _cam(fx=1e-9), CameraModelError, r"fx=1e-09 px gives a 180 degree field of view"),
    ("fov tiny from fy", lambda: _cam(fy=1e9), CameraModelError, r"fy=1e\+09 px gives a .* degree field of view"),
    ("cx outside", lambda: _cam(cx=400.0), CameraModelError, r"cx=400 px: the principal point must lie in the image"),
    ("cy negative", lambda: _cam(cy=-5.0), CameraModelError, r"cy=-5 px"),
    ("from_fov 180", lambda: CameraIntrinsics.from_fov(320, 240, 180.0), CameraModelError, r"fov_y_deg: .*180"),
    ("from_fov nan", lambda: CameraIntrinsics.from_fov(320, 240, float("nan")), CameraModelError, r"fov_y_deg"),
    ("from_fov str", lambda: CameraIntrinsics.from_fov(320, 240, "50"), InputTypeError, r"fov_y_deg: .*str"),
    (
        "point behind camera",
        lambda: _cam().project(np.array([[0.0, 0.0, 1.0], [0.1, 0.1, -1.0]])),
        CameraModelError,
        r"points: 1 point\(s\) at z <= 0 \(behind the camera\) at indices \[1\]",
    ),
    ("point in camera plane", lambda: _cam().project(np.array([0.1, 0.0, 0.0])), CameraModelError, r"points: .*z <= 0"),
    ("point nan depth", lambda: _cam().project(np.array([0.1, 0.0, np.nan])), CameraModelError, r"points: "),
    (
        "from_K skew",
        lambda: CameraIntrinsics.from_K([[500, 1, 160], [0, 500, 120], [0, 0, 1]], 320, 240),
        ShapeError,
        "K",
    ),
    # ---- wrong Python types
    ("fx string", lambda: _cam(fx="500"), InputTypeError, r"fx: expected a real number, got str"),
    ("fx complex", lambda: _cam(fx=500 + 1j), InputTypeError, r"fx: expected a real number, got complex"),
    ("fx bool", lambda: _cam(fx=True), InputTypeError, r"fx: expected a real number, got bool"),
    ("width float", lambda: _cam(width=320.5), InputTypeError, r"width: expected an int"),
    ("height None", lambda: _cam(height=None), InputTypeError, r"height: expected an int"),
    (
        "poses string",
        lambda: _grasps(poses="eye"),
        InputTypeError,
        r"poses: expected an array of real numbers, got str",
    ),
    ("poses dict", lambda: _grasps(poses={"a": 1}), InputTypeError, r"poses: .*got dict"),
    ("poses None", lambda: _grasps(poses=None), InputTypeError, r"poses: .*got NoneType"),
    ("poses complex", lambda: _grasps(poses=np.eye(4, dtype=complex)[None]), InputTypeError, r"poses: .*complex"),
    ("poses bool", lambda: _grasps(poses=np.eye(4, dtype=bool)[None]), InputTypeError, r"poses: .*bool"),
    ("poses ragged", lambda: _grasps(poses=[[1, 2], [3]]), InputTypeError, r"poses: not an array of real numbers"),
    ("widths strings", lambda: _grasps(widths=np.array(["0.04"])), InputTypeError, r"widths: expected real numbers"),
    ("scores bool", lambda: _grasps(scores=np.array([True])), InputTypeError, r"scores: .*bool"),
    ("gripper string", lambda: _grasps(gripper="panda"), InputTypeError, r"gripper: expected a ParallelJawGripper"),
    ("context gripper None", lambda: CodecContext(gripper=None), InputTypeError, r"gripper: expected a Parallel"),
    ("context intrinsics dict", lambda: CodecContext(intrinsics=CAM), InputTypeError, r"intrinsics: expected a Camera"),
    (
        "context pose strings",
        lambda: CodecContext(T_base_from_cam=np.full((4, 4), "1")),
        InputTypeError,
        r"T_base_from_cam: expected real numbers",
    ),
    ("encode a dict", lambda: _codec("monograsp").encode({"poses": 1}, CTX), InputTypeError, r"grasps: expected a G"),
    ("encode no context", lambda: _codec("contact_graspnet").encode(GOOD, None), InputTypeError, r"context: expected"),
    ("decode a dict context", lambda: _codec("l2g").decode({}, {"K": 1}), InputTypeError, r"context: expected a Codec"),
    ("mask of a list", lambda: _codec("l2g").representable_mask([1], CTX), InputTypeError, r"grasps: expected a G"),
    ("load_scene of an int", lambda: _load_scene(42), InputTypeError, r"path: expected a scene folder path, got int"),
    ("view index str", lambda: _sample_scene().view("0"), InputTypeError, r"view: expected an int view index"),
    ("view out of range", lambda: _sample_scene().view(3), IndexError, r"view 3 out of range"),
    ("generate a dict", lambda: _generate({"output_dir": "x"}), InputTypeError, r"cfg: expected a GenerateConfig"),
    ("infer one input", lambda: _make_batch("not a list"), InputTypeError, r"inputs: expected a sequence"),
    ("infer a dict input", lambda: _make_batch([{"rgb": 1}]), InputTypeError, r"inputs: entries \[0\] are not"),
    ("write_scene a dict", lambda: _write_scene({}), GraspkitError, r"scene: expected a SceneData, got dict"),
    # ---- typo'd factory options from the API
    (
        "factory option typo",
        lambda: _registry_create("detector", "heatmap", backbon="resnet18"),
        ConfigError,
        r"detector 'heatmap': unknown option\(s\) \['backbon'\]; it takes \[.*'backbone'",
    ),
    (
        "codec option typo",
        lambda: _registry_create("representation", "monograsp", min_sine=0.1),
        ConfigError,
        r"representation 'monograsp': unknown option\(s\) \['min_sine'\]",
    ),
]


def _load_scene(path):
    from graspkit.data.format import load_scene

    return load_scene(path)


def _sample_scene():
    from graspkit.bundled import bundled_scene_dir

    return _load_scene(bundled_scene_dir())


def _generate(cfg):
    from graspkit.data.generate import generate_dataset

    return generate_dataset(cfg)


def _make_batch(inputs):
    from graspkit.infer.app import make_batch

    return make_batch(inputs)


def _write_scene(scene):
    import tempfile

    from graspkit.data.format import write_scene

    with tempfile.TemporaryDirectory() as d:
        return write_scene(d, 0, scene)


def _registry_create(slot, name, **options):
    from graspkit.registry import get_registry

    return get_registry().create(slot, name, **options)


@pytest.mark.parametrize(("call", "error", "match"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_a_named_error(call, error, match):
    with pytest.raises(error, match=match) as info:
        call()
    assert isinstance(info.value, GraspkitError)


def test_a_good_camera_and_grasps_still_pass():
    """The checks refuse only what is wrong (numpy scalars, ints and a 170-degree lens are fine)."""
    cam = CameraIntrinsics(fx=np.float32(500), fy=500, cx=np.float64(159.5), cy=119, width=np.int64(320), height=240)
    assert cam.width == 320 and isinstance(cam.width, int)
    wide = CameraIntrinsics.from_fov(320, 240, 170.0)
    assert wide.fy == pytest.approx(120.0 / np.tan(np.deg2rad(85.0)))
    assert CodecContext(intrinsics=cam, gripper=ParallelJawGripper.panda()).intrinsics is cam
    np.testing.assert_allclose(cam.project(np.array([0.1, 0.0, 1.0])), [209.5, 119.0])


# ============================================================================ image vs intrinsics
def _png(path: Path, h: int, w: int, mode: str = "RGB") -> Path:
    if mode == "RGB":
        Image.fromarray(np.full((h, w, 3), 128, np.uint8)).save(path)
    elif mode == "I;16":
        Image.fromarray(np.full((h, w), 40000, np.uint16)).save(path)
    elif mode == "L":
        Image.fromarray(np.full((h, w), 128, np.uint8)).save(path)
    return path


K320 = [300.0, 300.0, 159.5, 119.5, 320, 240]


@pytest.mark.parametrize(
    ("shape", "mode", "intrinsics", "rescale", "match"),
    [
        ((480, 640), "RGB", K320, False, r"rgb\.png: the image is 640x480 px but the intrinsics are for 320x240"),
        ((60, 100), "RGB", K320, False, r"the image is 100x60 px but the intrinsics are for 320x240"),
        ((60, 100), "RGB", K320, True, r"100x60 .* different aspect ratio .* rescale_intrinsics cannot fix it"),
        ((240, 320), "I;16", K320, False, r"rgb\.png is a 'I;16' image \(16-bit grey\)"),
        ((240, 320), "L", K320, False, r"rgb\.png is a 'L' image \(8-bit grey\)"),
    ],
    ids=["640x480 vs 320x240", "100x60", "100x60 rescaled", "16-bit", "grey"],
)
def test_image_must_fit_the_intrinsics(tmp_path, shape, mode, intrinsics, rescale, match):
    """Regression (finding 5): a 640x480 image with a 320x240 camera's intrinsics, a 100x60 image
    and a 16-bit PNG all gave grasps with rc 0."""
    from graspkit.infer.app import InferInputError, load_image_input

    path = _png(tmp_path / "rgb.png", *shape, mode=mode)
    with pytest.raises(InferInputError, match=match):
        load_image_input(path, intrinsics, EYE, rescale_intrinsics=rescale)


def test_rescale_intrinsics_scales_exactly(tmp_path):
    """A 640x480 resize of the 320x240 camera: f doubles; pixel centres map as (c + 0.5) * 2 - 0.5."""
    from graspkit.infer.app import load_image_input

    inp = load_image_input(_png(tmp_path / "big.png", 480, 640), K320, EYE, rescale_intrinsics=True)
    k = inp.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (600.0, 600.0, 319.5, 239.5, 640, 480)
    # the same ray through both cameras: a point seen at the 320x240 pixel (u, v) is at (2u + 0.5, 2v + 0.5)
    p = np.array([0.05, -0.02, 0.7])
    small = CameraIntrinsics(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=320, height=240).project(p)
    np.testing.assert_allclose(k.project(p), 2 * small + 0.5)


def test_four_value_intrinsics_are_refused(tmp_path):
    from graspkit.infer.app import load_image_input

    with pytest.raises(ConfigError, match=r"intrinsics: expected \[fx, fy, cx, cy, width, height\].*append"):
        load_image_input(_png(tmp_path / "rgb.png", 240, 320), K320[:4], EYE)


# ============================================================================ output paths, CLI
def test_infer_output_dir_is_checked_before_any_work(tmp_path, monkeypatch):
    """Regression: an unwritable output_dir was reported only after the inference, as a raw
    FileNotFoundError. Now it is an OutputPathError before the pipeline is built."""
    import graspkit.infer.app as app
    from graspkit.config import compose_config

    built = []
    monkeypatch.setattr(app, "build_pipeline", lambda conf: built.append(conf))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    cfg = compose_config("infer", ["scene=bundled", f"output_dir={blocker / 'sub'}"])
    with pytest.raises(OutputPathError, match=r"output_dir: cannot create .*file/sub"):
        app.infer_task(cfg)
    cfg = compose_config("infer", ["scene=bundled", f"output_dir={blocker}"])
    with pytest.raises(OutputPathError, match=r"output_dir: .*file exists and is not a directory"):
        app.infer_task(cfg)
    assert built == []


def test_generate_output_dir_is_checked(tmp_path):
    from graspkit.data.generate import GenerateConfig, generate_dataset

    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputPathError, match=r"output_dir: .*file exists and is not a directory"):
        generate_dataset(GenerateConfig(output_dir=str(blocker), n_scenes=1, progress=False))


def _one_line(err: str) -> str:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    ("argv", "rc", "match"),
    [
        (["sheet", "--view", "5", "BUNDLED"], 2, r"graspkit sheet: error: scene_000000: view 5 out of range"),
        (["sheet", "BUNDLED", "--out", "/nonexistent_dir_xyz/s.png"], 2, r"--out: directory /nonexistent_dir_xyz"),
        (["sheet", "/no/such/scene"], 2, r"/no/such/scene: no such scene folder"),
        (["checkpoint", "verify", "/no/such/dir"], 2, r"/no/such/dir: no such checkpoint directory"),
        (["infer", "no_such_key=1"], 1, r"graspkit infer: error: ConfigCompositionException: .*no_such_key"),
        (["infer", "scene=bundled", "view=7", "OUT"], 2, r"view: .*view 7 out of range"),
        (["infer", "scene=bundled", "intrinsics=[1,2,3,4]", "OUT"], 2, r"intrinsics.*come from the scene"),
        (["generate", "n_scenes=0", "OUT"], 2, r"n_scenes"),
    ],
    ids=["sheet view", "sheet out", "sheet scene", "checkpoint dir", "hydra key", "infer view", "infer", "generate"],
)
def test_cli_errors_are_one_line(tmp_path, capsys, argv, rc, match):
    from graspkit.bundled import bundled_scene_dir
    from graspkit.cli import main

    argv = [str(bundled_scene_dir()) if a == "BUNDLED" else a for a in argv]
    argv = [f"output_dir={tmp_path / 'out'}" if a == "OUT" else a for a in argv]
    assert main([*argv, f"hydra.run.dir={tmp_path / 'run'}"] if argv[0] in ("infer", "generate") else argv) == rc
    err = _one_line(capsys.readouterr().err)
    assert re.search(match, err), err


def test_cli_debug_shows_the_traceback(monkeypatch):
    from graspkit.cli import main
    from graspkit.data.format import SceneFormatError

    with pytest.raises(SceneFormatError):
        main(["--debug", "sheet", "/no/such/scene"])
    monkeypatch.setenv("GRASPKIT_DEBUG", "1")
    with pytest.raises(SceneFormatError):
        main(["sheet", "/no/such/scene"])

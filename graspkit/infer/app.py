"""``graspkit infer``: grasps for one image, written as grasp files, an overlay and a 3D scene.

Input (exactly one of):
    * ``scene=<dataset scene folder> view=<k>``: the view's RGB, intrinsics and ``T_base_from_cam``
      and the scene's platform normal. Per-pixel ground truth (``depth``, ``sensor_depth``,
      ``normals``, ``normal_valid``) and the valid keypoints are handed to the pipeline **only**
      when one of its components consumes them (``normal_source=from_depth`` / ``oracle``,
      ``detector=oracle``); the scene's object meshes go into the 3D scene.
    * ``image=<rgb png/jpg> intrinsics=[fx,fy,cx,cy,width,height] T_base_from_cam=<4x4 nested list | .npy>``,
      and optionally ``depth=<.npy in metres | 16-bit png times depth_scale>`` (handed to a
      depth-consuming normal source and back-projected into the 3D scene) and ``platform_normal``.
      ``width, height`` are the image size the intrinsics were calibrated for: an image of another
      size is refused, unless ``rescale_intrinsics=true`` (a resized image of the same aspect
      ratio: the intrinsics are scaled with :meth:`CameraIntrinsics.resized`). The image must be
      8-bit RGB (``RGB``, ``RGBA`` with alpha dropped, or palette); a 16-bit or grey image is refused.
    * ``image=<folder>``: every image in it (``IMAGE_SUFFIXES``, sorted by name), one camera for all,
      ``batch_size`` images per forward pass, with a progress bar. Outputs go to
      ``output_dir/<image stem>/``; an image that cannot be read or run is skipped and reported by name
      at the end (``output_dir/folder_summary.json``, and a non-zero exit), after every good image's
      outputs are written.

Pipeline: ``checkpoint=<dir>`` (:func:`graspkit.pipeline.checkpoint.load_pipeline`, digests
verified), or the pipeline config groups (``representation``, ``detector``, ``normal_source``,
``head``, ``backbone``, ``crop``) for oracle or untrained runs. ``top_k`` / ``score_threshold``
override the pipeline's when set.

Outputs, in ``output_dir`` (default: the Hydra run directory):

=======================  =======  ============================================================
file                     frame    content (:mod:`graspkit.infer.exports` documents the formats)
=======================  =======  ============================================================
``grasps.npz``           base     graspkit npz: poses, widths, scores, contacts, gripper
``grasps.json``          base     the same as JSON (frame and units stated)
``grasps_graspnet.npy``  camera   GraspNet-1Billion ``(N, 17)`` (``graspnet_frame`` to change)
``grasps_acronym.npz``   base     ACRONYM key names (npz; HDF5 needs h5py)
``overlay.png``          image    contact lines, approach stubs, keypoints, score colours
``scene.glb``            base     table, objects or point cloud, one gripper node per grasp
``summary.json``                  counts, per-stage latency (ms), files and frames, config
=======================  =======  ============================================================

The function API (:func:`infer`) takes a batch of :class:`InferenceInput` (same image size) and
returns one :class:`InferenceResult` per image; :func:`write_outputs` writes one of them.
Device-agnostic: ``device=auto`` picks CUDA when available.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, NonNegativeInt, PositiveFloat, PositiveInt, model_validator

from graspkit.config.schema import ComponentConfig
from graspkit.core import se3
from graspkit.core.arrays import to_numpy
from graspkit.core.errors import ConfigError, ParameterError
from graspkit.core.grasps import GraspSet
from graspkit.infer.exports import save_acronym, save_graspnet, save_grasps_json, save_grasps_npz
from graspkit.infer.overlay import draw_grasp_overlay, save_overlay
from graspkit.infer.scene3d import depth_to_base_points, grasp_scene, save_glb
from graspkit.infer.timing import timed_predict
from graspkit.io import atomic_write_json
from graspkit.pipeline.device import resolve_device
from graspkit.pipeline.inputs import (
    IMAGE_SUFFIXES,
    MAP_KEYS,
    InferenceInput,
    InferInputError,
    camera_from_list,
    consumed_keys,
    load_image_input,
    load_scene_input,
    make_batch,
    pose_from_value,
)
from graspkit.pipeline.pipeline import (
    PIPELINE_HEAD_ARGS,
    ApproachSide,
    CropConfig,
    GraspPipeline,
    PipelineConfig,
)

__all__ = [
    "IMAGE_SUFFIXES",
    "MAP_KEYS",
    "OUTPUT_FILES",
    "InferConfig",
    "InferFolderError",
    "InferInputError",
    "InferenceInput",
    "InferenceResult",
    "build_pipeline",
    "infer",
    "infer_folder",
    "infer_task",
    "load_image_input",
    "load_scene_input",
    "make_batch",
    "resolve_device",
    "resolve_output_dir",
    "write_outputs",
]


OUTPUT_FILES: dict[str, str] = {
    "grasps_npz": "grasps.npz",
    "grasps_json": "grasps.json",
    "graspnet": "grasps_graspnet.npy",
    "acronym": "grasps_acronym.npz",
    "overlay": "overlay.png",
    "scene": "scene.glb",
    "summary": "summary.json",
}

# head options that GraspPipeline.from_config supplies itself (from the backbone group, the normal
# source and the gripper); the Hydra `head` group node lists the factory's defaults for them
_PIPELINE_SUPPLIED_HEAD_OPTIONS = PIPELINE_HEAD_ARGS


class InferFolderError(InferInputError):
    """``graspkit infer image=<folder>`` finished, but some images failed (named in the message and
    in ``folder_summary.json``); every other image's outputs were written.

    Attributes:
        failed: ``{image file name: reason}``.
    """

    def __init__(self, message: str, failed: Mapping[str, str]) -> None:
        super().__init__(message)
        self.failed = dict(failed)


# ============================================================================================ config
class InferConfig(BaseModel):
    """The ``graspkit infer`` job (``conf/infer.yaml``; see the module docstring)."""

    model_config = ConfigDict(extra="forbid")
    # input: a dataset scene view ...
    scene: str | None = None
    view: NonNegativeInt = 0
    verify: bool = True
    # ... or an image with its camera
    image: str | None = None
    intrinsics: list[float] | None = Field(
        None, description="[fx, fy, cx, cy, width, height]: px, and the image size they were calibrated for"
    )
    rescale_intrinsics: bool = False
    T_base_from_cam: list[list[float]] | str | None = Field(None, description="4x4 nested list or a .npy path")
    depth: str | None = Field(None, description=".npy (metres) or 16-bit .png (times depth_scale)")
    depth_scale: PositiveFloat = 0.001
    platform_normal: tuple[float, float, float] | None = None
    # pipeline
    checkpoint: str | None = None
    representation: ComponentConfig
    detector: ComponentConfig
    normal_source: ComponentConfig
    head: ComponentConfig
    backbone: ComponentConfig
    crop: CropConfig = Field(default_factory=CropConfig)
    top_k: PositiveInt | None = None
    score_threshold: float | None = Field(None, ge=0.0, le=1.0)
    approach_side: ApproachSide | None = None
    device: str = "auto"
    warmup: NonNegativeInt = 0
    # outputs
    output_dir: str | None = None
    graspnet_frame: Literal["camera", "base"] = "camera"
    graspnet_height: PositiveFloat = 0.02
    overlay_scale: PositiveInt = 4
    point_stride: PositiveInt = 2
    # a folder of images
    batch_size: PositiveInt = 4
    progress: bool = True

    @model_validator(mode="after")
    def _check(self) -> InferConfig:
        from graspkit.bundled import resolve

        # "bundled": the model / sample scene shipped in the package (graspkit.bundled)
        self.checkpoint = resolve(self.checkpoint, "model")
        self.scene = resolve(self.scene, "scene")
        if (self.scene is None) == (self.image is None):
            raise ValueError("give exactly one input: scene=<scene folder> (with view=<k>) or image=<rgb file>")
        if self.scene is not None:
            given = [k for k in ("intrinsics", "T_base_from_cam", "depth", "platform_normal") if getattr(self, k)]
            if given:
                raise ValueError(f"{given}: come from the scene with scene=...; only an image input takes them")
        else:
            missing = [k for k in ("intrinsics", "T_base_from_cam") if getattr(self, k) is None]
            if missing:
                raise ValueError(f"image=... needs {missing} too")
            camera_from_list(self.intrinsics)
            if self.depth is not None and Path(self.image).is_dir():  # type: ignore[arg-type]
                raise ValueError("depth: one depth file cannot go with a folder of images (image=<folder>)")
            if isinstance(self.T_base_from_cam, list):
                pose_from_value(self.T_base_from_cam, "T_base_from_cam")
            if self.platform_normal is not None:
                n = np.asarray(self.platform_normal, dtype=np.float64)
                if abs(np.linalg.norm(n) - 1.0) > 1e-6:
                    raise ValueError(f"platform_normal: must be a unit vector, got {list(self.platform_normal)}")
        resolve_device(self.device, check_available=False)
        self.pipeline_config()  # component names and options are checked now
        return self

    def pipeline_config(self) -> PipelineConfig:
        """The :class:`PipelineConfig` of the config groups (used when there is no checkpoint).

        The ``head`` group's node repeats the head factory's defaults for options the pipeline
        supplies itself (``backbone``, ``in_chans``, ...); those are dropped when they still hold
        the default and refused otherwise (set the backbone with the ``backbone`` group).
        """
        from graspkit.config.store import component_node

        defaults = component_node("head", self.head.name)["options"]
        options = dict(self.head.options)
        for key in _PIPELINE_SUPPLIED_HEAD_OPTIONS:
            if key in options:
                if key in defaults and options[key] == defaults[key]:
                    del options[key]
                else:
                    raise ConfigError(
                        f"head.options.{key}={options[key]!r}: set by the pipeline (backbone group, normal source, "
                        "gripper), not by the head's options"
                    )
        extra = {k: v for k, v in (("top_k", self.top_k), ("score_threshold", self.score_threshold),
                                   ("approach_side", self.approach_side)) if v is not None}  # fmt: skip
        return PipelineConfig(
            representation=self.representation,
            detector=self.detector,
            normal_source=self.normal_source,
            head=ComponentConfig(name=self.head.name, options=options),
            backbone=self.backbone,
            crop=self.crop,
            **extra,
        )


def resolve_output_dir(output_dir: str | None) -> Path:
    """``output_dir`` if given, else the Hydra run's output directory.

    Raises:
        ConfigError: no ``output_dir`` and no Hydra run (Hydra's compose API sets no HydraConfig).
    """
    from graspkit.config.hydra import job_output_dir

    return job_output_dir(output_dir, "output_dir")


def build_pipeline(conf: InferConfig) -> GraspPipeline:
    """The pipeline: :func:`graspkit.pipeline.checkpoint.load_pipeline` of ``conf.checkpoint``, else composed from
    the config groups (:meth:`InferConfig.pipeline_config`). Explicit ``top_k`` /
    ``score_threshold`` / ``approach_side`` override a checkpoint's.

    Raises:
        InferInputError: the checkpoint directory does not exist.
        CheckpointError: a corrupt, unstamped or unfitting checkpoint
            (:mod:`graspkit.pipeline.checkpoint`).
        ConfigError: a composition error of the pipeline.
    """
    if conf.checkpoint is None:
        return GraspPipeline.from_config(conf.pipeline_config())
    from graspkit.pipeline.checkpoint import load_pipeline

    path = Path(conf.checkpoint)
    if not path.is_dir():
        raise InferInputError(f"checkpoint: {path} is not a directory")
    pipeline = load_pipeline(path)
    if conf.top_k is not None:
        pipeline.top_k = int(conf.top_k)
    if conf.score_threshold is not None:
        pipeline.score_threshold = float(conf.score_threshold)
    if conf.approach_side is not None:
        pipeline.approach_side = conf.approach_side
    return pipeline


# ============================================================================================ inputs


# ============================================================================================ running
@dataclass(frozen=True, eq=False)
class InferenceResult:
    """The pipeline's output for one :class:`InferenceInput`.

    Attributes:
        input: the input.
        grasps: scored grasps in the base frame (float64, with contacts ``[P1, P2]``).
        keypoints: ``(N, 2)`` px of the detections that were decoded (row ``i`` = grasp ``i``).
        fields: the decoded representation fields ``(N, ...)``.
        dropped: ``reason -> count`` of detections not decoded.
        latency_ms: stage times of the batch the image was in (:mod:`graspkit.infer.timing`).
        batch_size: images in that batch.
        device: where the pipeline ran.
    """

    input: InferenceInput
    grasps: GraspSet
    keypoints: np.ndarray
    fields: dict[str, np.ndarray]
    dropped: dict[str, int]
    latency_ms: dict[str, float]
    batch_size: int
    device: str


def _pipeline_device(pipeline: torch.nn.Module) -> torch.device:
    for t in (*pipeline.parameters(), *pipeline.buffers()):
        return t.device
    return torch.device("cpu")


def infer(
    pipeline: GraspPipeline, inputs: Sequence[InferenceInput], *, device: Any = None, warmup: int = 0
) -> list[InferenceResult]:
    """Run ``pipeline`` on a batch of inputs (one forward pass), timing each stage.

    Args:
        pipeline: the pipeline (moved to ``device`` if given; otherwise its device is used).
        inputs: ``B >= 1`` inputs of one image size.
        device: torch device (``None``: the pipeline's).
        warmup: untimed passes before the timed one (one-time costs: allocation, cuDNN autotuning).

    Returns:
        ``B`` results, in input order.
    """
    if device is not None:
        pipeline.to(device)
    dev = _pipeline_device(pipeline) if device is None else torch.device(device)
    batch = make_batch(inputs, consumed_keys(pipeline), dev)
    for _ in range(int(warmup)):
        pipeline.predict(batch)
    pred, ms = timed_predict(pipeline, batch)
    return [
        InferenceResult(
            input=inp,
            grasps=pred.grasps[b],
            keypoints=pred.keypoints[b].detach().cpu().double().numpy(),
            fields={k: to_numpy(v) for k, v in pred.fields[b].items()},
            dropped=dict(pred.dropped[b]),
            latency_ms=dict(ms),
            batch_size=len(inputs),
            device=str(dev),
        )
        for b, inp in enumerate(inputs)
    ]


def write_outputs(
    result: InferenceResult,
    output_dir: str | os.PathLike,
    *,
    graspnet_frame: Literal["camera", "base"] = "camera",
    graspnet_height: float = 0.02,
    overlay_scale: int = 4,
    point_stride: int = 2,
    extra_summary: Mapping[str, Any] | None = None,
) -> dict[str, Path]:
    """Write every file of :data:`OUTPUT_FILES` for ``result`` into ``output_dir`` (atomically each).

    Returns:
        ``{kind: path}`` of the files written (kinds as in :data:`OUTPUT_FILES`).
    """
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    inp, grasps = result.input, result.grasps
    T_cam_from_base = se3.pose_inverse(inp.T_base_from_cam)
    paths = {k: out / name for k, name in OUTPUT_FILES.items()}
    gripper = grasps.gripper

    save_grasps_npz(paths["grasps_npz"], grasps)
    save_grasps_json(paths["grasps_json"], grasps)
    if graspnet_frame == "camera":
        to_cam = {"T_target_from_frame": T_cam_from_base, "target_frame": "camera"}
        save_graspnet(paths["graspnet"], grasps, height=graspnet_height, **to_cam)
    else:
        save_graspnet(paths["graspnet"], grasps, height=graspnet_height)
    save_acronym(paths["acronym"], grasps)
    overlay = draw_grasp_overlay(
        inp.rgb,
        grasps,
        inp.intrinsics,
        T_cam_from_frame=T_cam_from_base,
        keypoints=result.keypoints,
        scale=overlay_scale,
        title=inp.name,
    )
    save_overlay(paths["overlay"], overlay)
    points = colors = None
    if not inp.objects and "depth" in inp.maps:
        points, colors = depth_to_base_points(
            inp.maps["depth"], inp.intrinsics, inp.T_base_from_cam, rgb=inp.rgb, stride=point_stride
        )
    scene = grasp_scene(
        grasps,
        gripper=gripper,
        objects=inp.objects,
        points=points,
        point_colors=colors,
        table_size=inp.table_size,
        platform_normal=inp.platform_normal,
    )
    save_glb(paths["scene"], scene)

    scores = np.asarray(to_numpy(grasps.scores), dtype=np.float64) if grasps.scores is not None else np.zeros(0)
    widths = np.asarray(to_numpy(grasps.widths), dtype=np.float64)
    frames = {
        "grasps_npz": "base",
        "grasps_json": "base",
        "graspnet": graspnet_frame,
        "acronym": "base",
        "overlay": "image",
        "scene": "base",
    }
    summary = {
        "input": inp.name,
        "image_size": [inp.intrinsics.width, inp.intrinsics.height],
        "num_grasps": len(grasps),
        "num_detections": len(grasps) + sum(result.dropped.values()),
        "dropped": result.dropped,
        "scores": _stats(scores),
        "widths_m": _stats(widths),
        "latency_ms": result.latency_ms,
        "batch_size": result.batch_size,
        "device": result.device,
        "files": {k: {"path": paths[k].name, "frame": f} for k, f in frames.items()},
        **dict(extra_summary or {}),
    }
    atomic_write_json(paths["summary"], summary, allow_nan=False)
    return paths


def _stats(a: np.ndarray) -> dict[str, float] | None:
    if a.size == 0:
        return None
    return {"min": float(a.min()), "max": float(a.max()), "mean": float(a.mean())}


def format_summary_line(result: InferenceResult, output_dir: Path) -> str:
    """The one-line report ``graspkit infer`` prints."""
    ms = result.latency_ms
    n = len(result.grasps)
    scores = result.grasps.scores
    best = f"best {float(np.max(to_numpy(scores))):.2f}, " if n and scores is not None else ""
    dropped = sum(result.dropped.values())
    return (
        f"infer {result.input.name}: {n} grasps ({best}{dropped} dropped) in {ms['total']:.1f} ms "
        f"[detector {ms['detector']:.1f} | normals {ms['normal_source']:.1f} | crops+head {ms['crops_head']:.1f} | "
        f"decode {ms['decode']:.1f}] on {result.device} -> {output_dir}"
    )


def load_input(conf: InferConfig) -> InferenceInput:
    """The input named by ``conf`` (scene view or image)."""
    if conf.scene is not None:
        return load_scene_input(conf.scene, conf.view, verify=conf.verify)
    assert conf.image is not None and conf.intrinsics is not None and conf.T_base_from_cam is not None
    return load_image_input(
        conf.image,
        conf.intrinsics,
        conf.T_base_from_cam,
        depth=conf.depth,
        depth_scale=conf.depth_scale,
        platform_normal=conf.platform_normal,
        rescale_intrinsics=conf.rescale_intrinsics,
    )


def _output_options(conf: InferConfig) -> dict[str, Any]:
    return {
        "graspnet_frame": conf.graspnet_frame,
        "graspnet_height": conf.graspnet_height,
        "overlay_scale": conf.overlay_scale,
        "point_stride": conf.point_stride,
        "extra_summary": {
            "config": conf.model_dump(mode="json"),
            "pipeline": "checkpoint" if conf.checkpoint else "config groups (untrained unless oracle)",
            "torch": torch.__version__,
        },
    }


def infer_task(cfg: Any) -> int:
    """The ``graspkit infer`` Hydra task: validate, run, write the outputs, print one line.

    The output directory is checked (created, writable) before the pipeline is built or run.

    Args:
        cfg: the composed ``infer`` config (``DictConfig``, or a plain mapping).

    Returns:
        The number of grasps written.

    Raises:
        ConfigError: an invalid config (every problem listed). OutputPathError: an unusable
            ``output_dir``. InferInputError, SceneFormatError: unusable inputs. CheckpointError: a bad
            checkpoint. InferFolderError: some images of a folder failed (after the others' outputs
            were written). Errors of the pipeline's components as they are.
    """
    from graspkit.config import validate_config
    from graspkit.io import check_writable_dir

    conf = validate_config(InferConfig, cfg)
    output_dir = check_writable_dir(resolve_output_dir(conf.output_dir), "output_dir")
    device = resolve_device(conf.device)
    if conf.image is not None and Path(conf.image).is_dir():
        return infer_folder(conf, output_dir, device)
    inp = load_input(conf)
    pipeline = build_pipeline(conf)
    [result] = infer(pipeline, [inp], device=device, warmup=conf.warmup)
    write_outputs(result, output_dir, **_output_options(conf))
    print(format_summary_line(result, output_dir))
    return len(result.grasps)


FOLDER_SUMMARY = "folder_summary.json"


def list_images(folder: str | os.PathLike) -> list[Path]:
    """The image files of ``folder`` (suffix in :data:`IMAGE_SUFFIXES`), sorted by name.

    Raises:
        InferInputError: not a folder, or no images in it.
    """
    d = Path(folder)
    if not d.is_dir():
        raise InferInputError(f"image: {d} is not a folder")
    files = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InferInputError(f"image: {d} holds no images ({', '.join(IMAGE_SUFFIXES)})")
    return files


def infer_folder(conf: InferConfig, output_dir: Path, device: torch.device) -> int:
    """``graspkit infer image=<folder>``: every image of the folder, ``conf.batch_size`` per pass.

    Each image's outputs go to ``output_dir/<stem>/`` as soon as its batch is done. An image that
    cannot be loaded, run or written is recorded and the run goes on (a failing batch is retried
    image by image, so one bad image costs no good one its outputs). ``output_dir/folder_summary.json``
    lists every image with its status, grasp count or the reason it failed.

    Returns:
        The number of grasps written over all images.

    Raises:
        InferInputError: no images in the folder; the pipeline failed on every image.
        InferFolderError: after everything else was written, when some images failed.
    """
    from tqdm import tqdm

    from graspkit.io import atomic_write_json

    assert conf.image is not None and conf.intrinsics is not None and conf.T_base_from_cam is not None
    files = list_images(conf.image)
    stems = [p.stem for p in files]
    dupes = sorted({s for s in stems if stems.count(s) > 1})
    if dupes:
        raise InferInputError(f"image: {conf.image}: images share output names {dupes} (same stem, other suffix)")
    pipeline = build_pipeline(conf)
    done: dict[str, int] = {}
    failed: dict[str, str] = {}
    pending: dict[tuple[int, int], list[InferenceInput]] = {}

    def run(batch: list[InferenceInput]) -> None:
        try:
            results = infer(pipeline, batch, device=device, warmup=conf.warmup)
        except Exception as exc:
            if len(batch) == 1:
                failed[batch[0].name] = _reason(exc)
                return
            for one in batch:  # find the culprit; the others still get their outputs
                run([one])
            return
        for res in results:
            try:
                write_outputs(res, output_dir / Path(res.input.name).stem, **_output_options(conf))
            except Exception as exc:
                failed[res.input.name] = _reason(exc)
                continue
            done[res.input.name] = len(res.grasps)

    bar = tqdm(total=len(files), desc=f"infer {Path(conf.image).name}", unit="image", disable=not conf.progress)
    for path in files:
        try:
            inp = load_image_input(
                path,
                conf.intrinsics,
                conf.T_base_from_cam,
                depth_scale=conf.depth_scale,
                platform_normal=conf.platform_normal,
                rescale_intrinsics=conf.rescale_intrinsics,
            )
        except (ParameterError, OSError) as exc:
            failed[path.name] = _reason(exc)
            bar.update()
            continue
        group = pending.setdefault((inp.intrinsics.height, inp.intrinsics.width), [])
        group.append(inp)
        if len(group) == conf.batch_size:
            run(group)
            bar.update(len(group))
            group.clear()
    for group in pending.values():
        if group:
            run(group)
            bar.update(len(group))
    bar.close()
    images = {
        p.name: {"status": "ok", "num_grasps": done[p.name], "out_dir": p.stem}
        if p.name in done
        else {"status": "failed", "reason": failed.get(p.name, "not processed")}
        for p in files
    }
    atomic_write_json(output_dir / FOLDER_SUMMARY, {"folder": str(conf.image), "images": images}, allow_nan=False)
    total = sum(done.values())
    print(f"infer {conf.image}: {len(done)} of {len(files)} images, {total} grasps -> {output_dir}")
    if failed:
        names = ", ".join(f"{name} ({why})" for name, why in sorted(failed.items()))
        raise InferFolderError(
            f"{len(failed)} of {len(files)} images failed (the other {len(done)} were written; "
            f"{output_dir / FOLDER_SUMMARY}): {names}",
            failed,
        )
    return total


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, ParameterError) else f"{type(exc).__name__}: {text}"

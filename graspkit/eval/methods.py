"""Grasp methods for the evaluation protocols: one interface over learned pipelines, depth baselines
and an oracle.

A :class:`GraspMethod` turns one observation batch of ``B`` images into ``B`` scored
:class:`~graspkit.core.grasps.GraspSet` s in the **base frame**, sorted **best first** (descending
score, ties in the method's own order). The protocols (:mod:`graspkit.eval.protocols`) execute the
first grasps of that list, or the one nearest the camera.

Inputs: every method declares what it ``consumes`` (names of :data:`INPUTS`), and the protocols hand
it only that (:func:`observation_batch`), so a depth baseline never sees the RGB image and a learned
RGB pipeline never sees depth unless a component of it reads depth:

=============== ===================================================================================
input           batch keys (``B`` images; the layout of :func:`graspkit.infer.app.make_batch`)
=============== ===================================================================================
``rgb``         ``image (B, 3, H, W)`` float32 sRGB in ``[0, 1]``
``sensor_depth`` ``sensor_depth (B, 1, H, W)`` float32 m, camera ``z``, 0 = no return (simulated sensor)
``gt_depth``    ``depth (B, 1, H, W)`` float32 m, exact (ground truth)
``gt_normals``  ``normals (B, 3, H, W)`` float32 outward unit normals, OpenCV camera frame, and
                ``normal_valid (B, 1, H, W)`` bool
``gt_objects``  ``objects``: ``B`` lists of :class:`~graspkit.data.format.PlacedObject` (true meshes
                and poses, base frame); ``object_parts``: per image and object the convex parts
                (object frame) the physics simulates; ``obstacles``: ``B`` lists of
                ``(mesh, T_base_from_mesh)`` (the table)
=============== ===================================================================================

Every batch also has ``K (B, 3, 3)``, ``T_base_from_cam (B, 4, 4)`` (OpenCV camera: x right, y
down, z forward) and ``platform_normal (B, 3)`` (base frame, ``+z`` for generated scenes).

Methods (registered by :mod:`graspkit.builtin.methods` in the ``method`` slot):

* ``monograsp`` — a trained :class:`~graspkit.pipeline.GraspPipeline` (``checkpoint=<dir>``,
  :func:`graspkit.train.load_pipeline`); ``normal_source=<name>`` swaps the checkpoint's normal
  source for a registered one without weights (``oracle``, ``from_depth``, ``none``) — the head must
  accept the new crops (``none`` only fits a head trained without normals, which predicts ``n_x``);
  the replacement keeps the checkpoint's ``closing_direction`` setting (:func:`replacement_normal_source`).
  The diagnosis ladder: ``detector=oracle`` and ``oracle_fields=[d, ...]`` take the keypoints and
  head fields from :class:`GroundTruthLabels` (then the method also consumes ``gt_objects`` and
  ``gt_depth``); ``ladder=<rung>`` sets detector, normal source and oracle fields for one rung
  (:func:`ladder_overrides`); ``collision_check`` selects grasps against the table plane and the
  predicted contacts (:mod:`graspkit.pipeline.selection`). Each variant is its own column.
* ``monograsp_no_normals`` — the paper's "w/o normals" ablation: a checkpoint trained with
  ``normal_source=none`` (checked); the ablation is two checkpoints, with and without normals.
* ``depth_sensor`` / ``depth_gt`` / ``depth_mono`` — :class:`~graspkit.baselines.DepthGraspPipeline`
  on simulated sensor depth (the Contact-GraspNet row), on exact depth (an upper bound of the
  geometry) and on depth predicted by a trained :class:`~graspkit.baselines.MonoDepthNet`
  (``model_dir=<dir>``; the NeWCRFs + Contact-GraspNet row).
* ``oracle`` — :class:`OracleMethod`: the generator's own antipodal labels on the true meshes,
  filtered by the trial's reachability (a sanity upper bound of the protocols).

A method whose model path is missing raises :class:`~graspkit.core.errors.ConfigError` naming the
command that makes one (:data:`MODEL_COMMANDS`).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from graspkit.core import se3
from graspkit.core.errors import ConfigError, FieldError, FrameError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper

__all__ = [
    "BATCH_KEY_INPUTS",
    "INPUTS",
    "MODEL_COMMANDS",
    "MODEL_PATH_OPTIONS",
    "DepthBaselineMethod",
    "GraspMethod",
    "GroundTruthLabels",
    "OracleMethod",
    "PipelineMethod",
    "build_method",
    "ladder_overrides",
    "ladder_stages",
    "load_monograsp_method",
    "missing_model_error",
    "model_path_option",
    "replacement_normal_source",
    "sort_best_first",
]

INPUTS: dict[str, tuple[str, ...]] = {
    "rgb": ("image",),
    "sensor_depth": ("sensor_depth",),
    "gt_depth": ("depth",),
    "gt_normals": ("normals", "normal_valid"),
    "gt_objects": ("objects", "object_parts", "obstacles"),
}
"""Input name -> the batch keys it puts into a method's batch (module docstring)."""

BATCH_KEY_INPUTS: dict[str, str] = {"image": "rgb", "sensor_depth": "sensor_depth", "depth": "gt_depth",
                                    "normals": "gt_normals", "normal_valid": "gt_normals"}  # fmt: skip
"""Batch key a pipeline component reads -> the protocol input that provides it."""

MODEL_PATH_OPTIONS = ("checkpoint", "model_dir")
"""Factory options that name a trained model's directory (filled from ``models.<method>``)."""

MODEL_COMMANDS: dict[str, str] = {
    "monograsp": (
        "graspkit generate n_scenes=8 && graspkit generate style_split=unseen n_scenes=4 && "
        "graspkit train output_dir=models/monograsp   (then models.monograsp=models/monograsp)"
    ),
    "monograsp_no_normals": (
        "graspkit train normal_source=none output_dir=models/monograsp_no_normals   "
        "(same data as monograsp; then models.monograsp_no_normals=models/monograsp_no_normals)"
    ),
    "depth_mono": (
        'python -c "from graspkit.baselines.mono_depth import train_mono_depth; '
        "train_mono_depth('data/familiar_seen', out_dir='models/mono_depth')\"   "
        "(after graspkit generate; then models.depth_mono=models/mono_depth)"
    ),
}
"""How to make the model each learned method loads (quoted in missing-model errors)."""


def missing_model_error(method: str, option: str) -> ConfigError:
    """The :class:`ConfigError` of a learned method without a model directory."""
    how = MODEL_COMMANDS.get(method, "train one and pass its directory")
    return ConfigError(
        f"method {method!r} needs a trained model: {option} is null. Set models.{method}=<dir> "
        f"(or method.options.{option}=<dir>). Make one with: {how}"
    )


# ============================================================================================ protocol
@runtime_checkable
class GraspMethod(Protocol):
    """What the evaluation protocols run.

    Attributes:
        name: the method's name (the registry name for registered methods).
        consumes: names of :data:`INPUTS` the method reads.
    """

    name: str
    consumes: tuple[str, ...]

    def predict_grasps(self, batch: Mapping[str, Any]) -> list[GraspSet]:
        """``B`` GraspSets, base frame, scored, sorted best first (see :func:`sort_best_first`)."""
        ...

    def describe(self) -> dict[str, Any]:
        """JSON-able description (name, consumes, options, model paths) for result files."""
        ...


def sort_best_first(grasps: GraspSet, who: str) -> GraspSet:
    """``grasps`` (base frame, numpy float64) ordered by descending score, ties kept in order
    (:func:`best_first_order`).

    Raises:
        FrameError: the grasps are not in frame ``"base"``.
        FieldError: the grasps have no scores or non-finite scores.
    """
    order = best_first_order(grasps, who)
    return grasps.numpy().subset(order)


def best_first_order(grasps: GraspSet, who: str) -> np.ndarray:
    """``(N,)`` indices of ``grasps`` by descending score, ties kept in order (stable).

    Raises:
        FrameError: the grasps are not in frame ``"base"``.
        FieldError: not a GraspSet, no scores or non-finite scores.
    """
    if not isinstance(grasps, GraspSet):
        raise FieldError(f"{who}: expected a GraspSet per image, got {type(grasps).__name__}")
    if grasps.frame != "base":
        raise FrameError(f"{who}: grasps must be in the base frame, got frame {grasps.frame!r}")
    if grasps.scores is None:
        raise FieldError(f"{who}: grasps carry no scores; a method must rank its grasps")
    scores = np.asarray(grasps.numpy().scores, dtype=np.float64)
    if not np.all(np.isfinite(scores)):
        raise FieldError(f"{who}: non-finite grasp scores at {np.flatnonzero(~np.isfinite(scores))[:10].tolist()}")
    return np.argsort(-scores, kind="stable")


def _check_inputs(consumes: Sequence[str], who: str) -> tuple[str, ...]:
    bad = [c for c in consumes if c not in INPUTS]
    if bad:
        raise ConfigError(f"{who}: unknown inputs {bad}; known: {sorted(INPUTS)}")
    return tuple(dict.fromkeys(consumes))


# ============================================================================================ learned
class PipelineMethod:
    """A :class:`~graspkit.pipeline.GraspPipeline` as a :class:`GraspMethod`.

    ``consumes`` is ``rgb`` plus whatever the detector and normal source read
    (:func:`graspkit.infer.app.consumed_keys` mapped by :data:`BATCH_KEY_INPUTS`).

    Raises:
        ConfigError: a component reads a batch key the protocols cannot provide (ground-truth
            keypoints of ``detector=oracle``).
    """

    def __init__(
        self,
        pipeline: Any,
        *,
        name: str = "monograsp",
        info: Mapping[str, Any] | None = None,
        labels: GroundTruthLabels | None = None,
    ) -> None:
        from graspkit.pipeline.inputs import consumed_keys
        from graspkit.pipeline.oracle import oracle_field_keys

        self.pipeline = pipeline
        self.name = name
        self.labels = labels
        used = ["rgb"]
        keys = dict(consumed_keys(pipeline))
        oracle_fields = tuple(getattr(pipeline, "oracle_fields", ()))
        dense = getattr(pipeline, "dense_oracle", {})
        for key in oracle_field_keys(oracle_fields, **dense) if oracle_fields else ():
            keys.setdefault(key, "field oracle")
        if getattr(pipeline, "depth_cue", "none").startswith("footprint_oracle"):  # the mask from true depth
            keys.setdefault("depth", "depth cue")
        for key, slot in keys.items():
            if key in ("platform_normal", "T_base_from_cam"):  # every batch has them
                continue
            if labels is not None and key in labels.provides:
                used += list(labels.consumes)
                continue
            if key not in BATCH_KEY_INPUTS:
                raise ConfigError(
                    f"method {name!r}: the pipeline's {slot} reads batch[{key!r}], which the evaluation protocols "
                    f"do not provide (they provide {sorted(BATCH_KEY_INPUTS)}); evaluate a trained {slot}, or "
                    "build the method with ground-truth labels (detector=oracle / oracle_fields / ladder)"
                )
            used.append(BATCH_KEY_INPUTS[key])
        self.consumes = _check_inputs(used, f"method {name!r}")
        self.info = dict(info or {})
        self.rank_log: list[np.ndarray] | None = None
        """None, or a list that every :meth:`predict_grasps` extends by one ``(K_b, F)`` array of
        ranking features per image, rows in the returned (best-first) order (``rank_data``)."""

    def predict_grasps(self, batch: Mapping[str, Any]) -> list[GraspSet]:
        if self.labels is not None:  # ground-truth keypoints and fields for the oracle stages
            batch = {**batch, **self.labels(batch)}
        param = next(self.pipeline.parameters(), None)
        if param is not None:  # the protocols build CPU batches; the weights may live elsewhere
            batch = {k: _to_device(v, param.device) for k, v in batch.items()}
        if self.rank_log is not None:
            self.pipeline.collect_rank_features = True
        pred = self.pipeline.predict(batch)
        out = []
        for b, g in enumerate(pred.grasps):
            order = best_first_order(g, f"method {self.name!r}, image {b}")
            out.append(g.numpy().subset(order))
            if self.rank_log is not None:
                self.rank_log.append(pred.rank_features[b][order])
        return out

    def describe(self) -> dict[str, Any]:
        ns = type(self.pipeline.normal_source).__name__
        return {"name": self.name, "consumes": list(self.consumes), "normal_source": ns, **self.info}


def _to_device(value: Any, device: Any) -> Any:
    import torch

    if isinstance(value, torch.Tensor):
        return value.to(device)
    if isinstance(value, dict):  # the labels' per-keypoint ``fields``
        return {k: _to_device(v, device) for k, v in value.items()}
    return value


class GroundTruthLabels:
    """Ground-truth keypoints and representation fields of an observation batch, for the oracle
    stages of the diagnosis ladder (``detector=oracle``, ``oracle_fields``).

    Per image: the :class:`OracleMethod`'s grasps (antipodal labels on the true meshes, reachable by
    the trial's approach, best first), expressed in the camera frame, oriented so that ``P1`` is the
    visible contact and kept where it is visible (within ``max_distance`` of the ground-truth depth's
    point cloud; :func:`graspkit.data.labels.visible_keypoints`, the dataset's rule) and the
    representation can express them; then encoded. The keypoint of a label is its encoded ``p`` (the
    projection of ``P1``) when the representation has ``p`` — so an all-ground-truth pipeline
    decodes exactly the oracle's grasps — else the visible keypoint pixel.

    Adds ``keypoints (B, Kmax, 2)`` float32 px, ``keypoint_mask (B, Kmax)`` bool and ``fields``:
    name -> ``(B, Kmax, ...)`` float32 (zero-padded, best first) to a batch; consumes
    ``gt_objects`` and ``gt_depth``.
    """

    consumes = ("gt_objects", "gt_depth")
    provides = ("keypoints", "keypoint_mask", "fields")

    def __init__(
        self,
        representation: Any,
        gripper: ParallelJawGripper | None = None,
        oracle: OracleMethod | None = None,
        *,
        max_distance: float = 0.005,
    ) -> None:
        self.representation = representation
        self.gripper = gripper or ParallelJawGripper.panda()
        self.oracle = oracle or OracleMethod()
        self.max_distance = float(max_distance)

    def describe(self) -> dict[str, Any]:
        return {"oracle": self.oracle.describe(), "max_distance": self.max_distance}

    def image_labels(self, batch: Mapping[str, Any], b: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``(keypoints (K, 2), fields name -> (K, ...))`` of image ``b``, best first."""
        from graspkit.data.labels import visible_keypoints
        from graspkit.pipeline.pipeline import context_from_batch

        for key in ("objects", "obstacles", "platform_normal", "depth"):
            if key not in batch:
                raise FieldError(f"ground-truth labels: batch has no {key!r} (consume gt_objects and gt_depth)")
        ctx = context_from_batch(batch, b, self.gripper)
        parts = batch.get("object_parts") or [None] * len(batch["objects"])
        normal = np.asarray(batch["platform_normal"][b], dtype=np.float64)
        grasps = self.oracle.grasps_for_scene(batch["objects"][b], batch["obstacles"][b], normal,
                                              seed=self.oracle.settings.seed + b, parts=parts[b])  # fmt: skip
        rep = self.representation
        empty = {f.name: np.zeros((0, *f.shape)) for f in rep.fields}
        if not len(grasps):
            return np.zeros((0, 2)), empty
        g_cam = grasps.transformed(se3.pose_inverse(ctx.T_base_from_cam), "camera")
        depth = np.asarray(batch["depth"][b]).reshape(ctx.intrinsics.height, ctx.intrinsics.width)
        kp = visible_keypoints(g_cam, depth, ctx.intrinsics, max_distance=self.max_distance)
        keep = kp.valid.copy()
        mask_fn = getattr(rep, "representable_mask", None)
        if mask_fn is not None:
            keep &= np.asarray(mask_fn(kp.grasps, ctx), dtype=bool)
        if not keep.any():
            return np.zeros((0, 2)), empty
        fields = {k: np.asarray(v, dtype=np.float64) for k, v in rep.encode(kp.grasps.subset(np.flatnonzero(keep)),
                                                                           ctx).items()}  # fmt: skip
        from graspkit.core.interfaces import fields_for_roles

        keypoint = fields_for_roles(rep, ["keypoint"]).get("keypoint")
        pixels = fields[keypoint] if keypoint in fields else kp.pixels[keep]
        return np.asarray(pixels, dtype=np.float64), fields

    def __call__(self, batch: Mapping[str, Any]) -> dict[str, Any]:
        import torch

        per_image = [self.image_labels(batch, b) for b in range(len(batch["objects"]))]
        k_max = max((len(p) for p, _ in per_image), default=0)
        B = len(per_image)
        keypoints = torch.zeros((B, k_max, 2), dtype=torch.float32)
        mask = torch.zeros((B, k_max), dtype=torch.bool)
        fields = {f.name: torch.zeros((B, k_max, *f.shape), dtype=torch.float32) for f in self.representation.fields}
        for b, (px, fs) in enumerate(per_image):
            n = len(px)
            keypoints[b, :n] = torch.as_tensor(px, dtype=torch.float32)
            mask[b, :n] = True
            for k, v in fs.items():
                fields[k][b, :n] = torch.as_tensor(v, dtype=torch.float32).reshape(n, *fields[k].shape[2:])
        return {"keypoints": keypoints, "keypoint_mask": mask, "fields": fields}


LADDER_ENDS = ("ground_truth", "learned")
"""Ladder rungs besides one learned stage: every stage from ground truth, every stage learned."""


def ladder_stages(pipeline: Any) -> tuple[str, ...]:
    """The learned stages of ``pipeline`` that have a ground-truth twin, in data-flow order:
    ``detector``, ``normals`` (when the normal source produces normals), then each field the head
    regresses (``d``, ``w``, ``phi``, and ``n_x`` without normals or with a normal source built with
    ``closing_direction=false``)."""
    stages = ["detector"]
    if getattr(pipeline.normal_source, "produces", ()):
        stages.append("normals")
    head = tuple(getattr(pipeline.head, "field_names", ()))
    stages += [f.name for f in pipeline.representation.fields if f.name in head]
    return tuple(stages)


def ladder_overrides(pipeline: Any, rung: str) -> tuple[str | None, str | None, tuple[str, ...]]:
    """``(detector, normal_source, oracle_fields)`` of ladder rung ``rung``: ``ground_truth`` (every
    stage of :func:`ladder_stages` from ground truth), ``learned`` (none), or a stage name (that
    stage learned, every other from ground truth). Ground truth of the detector is ``oracle``, of
    the normals the ``oracle`` normal source, of a head field the field oracle.

    Raises:
        ConfigError: ``rung`` is none of these.
    """
    stages = ladder_stages(pipeline)
    if rung not in (*LADDER_ENDS, *stages):
        raise ConfigError(f"ladder: {rung!r} is not a rung of this pipeline; choices: {[*LADDER_ENDS, *stages]}")
    gt = set() if rung == "learned" else set(stages) - {rung}
    fields = tuple(s for s in stages if s in gt and s not in ("detector", "normals"))
    return ("oracle" if "detector" in gt else None, "oracle" if "normals" in gt else None, fields)


def replacement_normal_source(
    current: Any, name: str, options: Mapping[str, Any] | None = None, registry: Any = None
) -> Any:
    """Registered normal source ``name`` built to replace ``current`` (a ladder rung's ``oracle``
    normals, an explicit ``normal_source=`` override) with the same ``closing_direction`` setting.

    When both produce normals and ``options`` do not set ``closing_direction``, the new source
    provides the closing direction exactly when ``current`` does, so the pipeline decodes with the
    head it was trained with: a head trained with ``closing_direction=false`` regresses ``n_x``
    and the oracle normals are then only its input channels (otherwise the head and the oracle
    would both claim ``n_x``, or, the other way round, neither).

    Raises:
        ConfigError: the new source cannot take the setting (no ``closing_direction`` option).
    """
    from graspkit.core.interfaces import provided_roles
    from graspkit.registry import get_registry

    reg = registry or get_registry()
    opts = dict(options or {})
    source = reg.create("normal_source", name, **opts)
    if "closing_direction" in opts or not all(
        "normals" in tuple(getattr(s, "produces", ())) for s in (current, source)
    ):
        return source
    want = "closing_direction" in provided_roles(current)
    if ("closing_direction" in provided_roles(source)) == want:
        return source
    try:
        return reg.create("normal_source", name, **opts, closing_direction=want)
    except ConfigError as exc:  # a source without the option (a plugin's)
        raise ConfigError(
            f"normal_source={name!r}: the pipeline's {type(current).__name__} has closing_direction={want}, and "
            f"{name!r} cannot be built with it to match: {exc}"
        ) from exc


def _weightless(module: Any) -> bool:
    return not (hasattr(module, "parameters") and any(p.requires_grad for p in module.parameters()))


DEFAULT_MAX_GRASPS = 5
"""How many grasps per image a learned MonoGraspNet method returns by default (best first,
:attr:`graspkit.pipeline.pipeline.GraspPipeline.max_grasps`): the single-object protocol executes
each position's first five (``single.grasps_per_position``), so its trials are the same as with
every grasp; the clutter protocol's nearest-grasp rule picks among these five instead of all 50
detections (chosen on library seed 17, README "Clutter removal"). ``max_grasps=0`` returns all;
so does ``graspkit evaluate-scenes`` unless ``max_grasps`` is given (a ranked-list metric over
``top_k``, :func:`graspkit.eval.stored.rank_every_grasp`)."""


def load_monograsp_method(
    checkpoint: str | None,
    *,
    name: str = "monograsp",
    normal_source: str | None = None,
    normal_source_options: Mapping[str, Any] | None = None,
    detector: str | None = None,
    oracle_fields: Sequence[str] | None = None,
    oracle_radius: float = 4.0,
    oracle_offsets: Mapping[str, float] | None = None,
    oracle_depth_margin: float = 0.0,
    rank_threshold: float | None = None,
    max_grasps: int | None = None,
    use_ranker: bool | None = None,
    ladder: str | None = None,
    collision_check: str | None = None,
    approach_side: str | None = None,
    depth_cue: str | None = None,
    footprint_tolerance: float | None = None,
    require_no_normals: bool = False,
    device: str = "cpu",
    top_k: int | None = None,
    score_threshold: float | None = None,
    nms_kernel: int | None = None,
) -> PipelineMethod:
    """A trained MonoGraspNet pipeline as a method, optionally with stages from ground truth.

    Args:
        checkpoint: directory accepted by :func:`graspkit.train.load_pipeline`; ``None`` raises.
        name: the method's name (errors and results). A method with a replaced stage is its own
            comparison column: ``"<name>[normal_source=<source>]"``,
            ``"<name>[detector=oracle,oracle_fields=d+w]"``, or for a ladder rung
            ``"<name>[gt=all]"`` / ``"<name>[learned=<stage>]"`` / ``"<name>[learned=all]"``; the
            selection options (``collision_check``, ``score_threshold``, ``top_k``, ``nms_kernel``) are appended.
        normal_source: ``None`` keeps the checkpoint's normal source; a registered name replaces
            it by a freshly built one, which must have no trainable weights (``oracle``,
            ``from_depth``, ``none``): the pipeline is recomposed, so a head that does not fit the
            new crops (channels, or ``n_x`` not regressed for ``none``) is a ConfigError. The new
            source takes the checkpoint's ``closing_direction`` setting unless
            ``normal_source_options`` set it (:func:`replacement_normal_source`); so do a ladder
            rung's oracle normals.
        normal_source_options: factory options of that normal source.
        detector: ``None`` keeps the checkpoint's detector; a registered detector without weights
            replaces it (``oracle``: the ground-truth keypoints of :class:`GroundTruthLabels`).
        oracle_fields: representation fields (not ``p``) taken from ground truth at each detection
            (:mod:`graspkit.pipeline.oracle`), e.g. ``["d"]``.
        oracle_radius: px; a detection within it of a label takes that label's fields.
        oracle_offsets: ``{field: m}`` added to ground-truth depth / width fields (those taken from
            ground truth by ``oracle_fields`` or the ladder rung;
            :func:`graspkit.pipeline.pipeline.check_oracle_offsets`), e.g. ``{"d": 0.005}`` with
            ``ladder=ground_truth``: how much depth error the grasps take. Named in the column
            (``d+0.005``).
        use_ranker: ``False`` drops the model's ranker (its grasps scored by the detector again; column
            ``ranker=off``); ``None`` / ``True`` keep it (:mod:`graspkit.pipeline.ranking`).
        rank_threshold: the pipeline's :attr:`~graspkit.pipeline.pipeline.GraspPipeline.rank_threshold`
            (grasps its ranker gives a lower ``P(success)`` are dropped); needs a model with a ranker.
            Named in the column (``rank_threshold=0.3``).
        max_grasps: the pipeline's :attr:`~graspkit.pipeline.pipeline.GraspPipeline.max_grasps`: at most
            this many grasps per image, best first (by the ranker's ``P(success)``, else the detector's
            score); ``0`` all; ``None`` :data:`DEFAULT_MAX_GRASPS`. Named in the column when it is not
            the default (``max_grasps=0``).
        oracle_depth_margin: m, the ground-truth labels' :attr:`OracleSettings.depth_margin`: only
            labels whose open hand is also clear this much deeper along its approach are ground
            truth (named in the column, ``depth_margin=0.02``).
        ladder: one rung of the diagnosis ladder (:func:`ladder_overrides`): ``ground_truth``,
            ``learned`` or the one stage that stays learned; excludes the three options above.
        collision_check: grasp selection against the table plane and the predicted contacts
            (:mod:`graspkit.pipeline.selection`: ``none`` or ``table``, ``cloud``, ``depth`` joined by ``+``);
            ``None`` keeps the checkpoint's setting. Named in the column (``collision_check=table``).
        approach_side: ``predicted``, ``camera`` or ``ray`` (:data:`graspkit.pipeline.pipeline.APPROACH_SIDES`:
            of each grasp and its mirror about the closing axis, the one from the camera's side / the
            one most perpendicular to the keypoint's viewing ray); ``None``
            keeps the checkpoint's setting. Named in the column (``approach_side=camera``).
        depth_cue: ``none``, ``footprint_oracle`` or ``footprint_oracle_nearer``
            (:data:`graspkit.pipeline.pipeline.DEPTH_CUES`: each
            detection's depth from its footprint on the table where it agrees with the head within
            ``footprint_tolerance`` m, default 0.03, the objects' mask from ground-truth depth, so the
            method also consumes ``gt_depth``); ``None`` keeps the checkpoint's setting. Named in the
            column (``depth_cue=footprint_oracle``).
        require_no_normals: the checkpoint must have been trained with ``normal_source=none``.
        device: torch device of the weights.
        top_k, score_threshold: override the pipeline's detection settings when given.
        nms_kernel: override the learned detector's peak-suppression window (cells,
            :func:`graspkit.components.detectors.decode_heatmap`); the oracle detector (a ladder's
            ground-truth rungs) has none and ignores it; a learned detector without one is a ConfigError.

    Raises:
        ConfigError: no checkpoint, a checkpoint that does not fit the request, ``ladder`` with
            explicit stage options, an unknown rung or field.
        CheckpointError: nothing loadable at ``checkpoint``.
    """
    if checkpoint is None:
        raise missing_model_error(name, "checkpoint")
    from graspkit.bundled import resolve

    # "bundled": graspkit/assets/model, or model_no_normals for the ablation
    checkpoint = resolve(checkpoint, "model_no_normals" if require_no_normals else "model")
    if not Path(checkpoint).exists():
        raise ConfigError(
            f"method {name!r}: checkpoint {checkpoint!r} does not exist. Make one with: "
            f"{MODEL_COMMANDS.get(name, MODEL_COMMANDS['monograsp'])}"
        )
    from graspkit.pipeline import GraspPipeline
    from graspkit.pipeline.checkpoint import load_pipeline
    from graspkit.registry import get_registry

    pipeline = load_pipeline(checkpoint, device=device)
    trained_with = type(pipeline.normal_source).__name__
    if require_no_normals and getattr(pipeline.normal_source, "produces", ()):
        raise ConfigError(
            f"method {name!r}: checkpoint {checkpoint!r} was trained with normals ({trained_with}); the ablation "
            f"needs one trained without: {MODEL_COMMANDS['monograsp_no_normals']}"
        )
    ladder_info = None
    if ladder is not None:
        if normal_source is not None or detector is not None or oracle_fields:
            raise ConfigError(
                f"method {name!r}: ladder={ladder!r} sets the detector, normal source and oracle fields itself; "
                "do not combine it with normal_source / detector / oracle_fields"
            )
        stages = ladder_stages(pipeline)
        detector, normal_source, fields = ladder_overrides(pipeline, ladder)
        oracle_fields = list(fields)
        ground = [s for s in stages if s != ladder] if ladder != "learned" else []
        ladder_info = {"rung": ladder, "stages": list(stages), "ground_truth": ground}
    oracle_fields = list(dict.fromkeys(oracle_fields or ()))
    reg = get_registry()
    new_normals, new_detector = pipeline.normal_source, pipeline.detector
    if normal_source is not None:
        new_normals = replacement_normal_source(pipeline.normal_source, normal_source, normal_source_options, reg)
        if not _weightless(new_normals):
            raise ConfigError(
                f"method {name!r}: normal_source={normal_source!r} has trainable weights that the checkpoint does not "
                "hold; use a checkpoint trained with it (normal_source=null) or one without weights"
            )
    if detector is not None:
        new_detector = reg.create("detector", detector)
        if not _weightless(new_detector):
            raise ConfigError(
                f"method {name!r}: detector={detector!r} has trainable weights that the checkpoint does not hold; "
                "only a detector without weights (oracle) can replace the trained one"
            )
    rebuild = collision_check is not None or approach_side is not None or depth_cue is not None
    rebuild = rebuild or footprint_tolerance is not None
    tolerance = pipeline.footprint_tolerance if footprint_tolerance is None else footprint_tolerance
    if normal_source is not None or detector is not None or oracle_fields or rebuild or oracle_offsets:
        saved_ranker = getattr(pipeline, "ranker", None)
        try:
            pipeline = GraspPipeline(
                pipeline.representation,
                new_detector.to(device),
                new_normals.to(device),
                pipeline.head,
                crop=pipeline.crop,
                top_k=pipeline.top_k,
                score_threshold=pipeline.score_threshold,
                gripper=pipeline.gripper,
                oracle_fields=oracle_fields,
                oracle_radius=oracle_radius,
                oracle_offsets=oracle_offsets,
                collision_check=pipeline.collision_check if collision_check is None else collision_check,
                approach_side=pipeline.approach_side if approach_side is None else approach_side,
                surface_stride=pipeline.surface_stride,
                min_height=pipeline.min_height,
                min_support=pipeline.min_support,
                depth_cue=pipeline.depth_cue if depth_cue is None else depth_cue,
                footprint_tolerance=tolerance,
                footprint_gap=pipeline.footprint_gap,
            ).eval()
            pipeline.ranker = saved_ranker
        except ConfigError as exc:
            raise ConfigError(
                f"method {name!r}: the checkpoint (trained with {trained_with}) does not fit "
                f"normal_source={normal_source!r}, detector={detector!r}, oracle_fields={oracle_fields}: {exc}. For "
                f"the no-normals ablation evaluate a checkpoint trained without normals: "
                f"{MODEL_COMMANDS['monograsp_no_normals']}"
            ) from exc
    if top_k is not None:
        pipeline.top_k = int(top_k)
    if score_threshold is not None:
        pipeline.score_threshold = float(score_threshold)
    if nms_kernel is not None:
        from graspkit.components.detectors import check_nms_kernel

        check_nms_kernel(nms_kernel)
        if hasattr(pipeline.detector, "nms_kernel"):
            pipeline.detector.nms_kernel = int(nms_kernel)
        elif not _weightless(pipeline.detector):  # the oracle detector suppresses nothing: nothing to set
            raise ConfigError(
                f"method {name!r}: nms_kernel={nms_kernel} needs a heatmap detector; this pipeline's detector is "
                f"{type(pipeline.detector).__name__}"
            )
    if use_ranker is False:
        pipeline.ranker = None
    if rank_threshold is not None:
        if getattr(pipeline, "ranker", None) is None:
            raise ConfigError(f"method {name!r}: rank_threshold={rank_threshold} needs a model with a ranker "
                              f"(a ranker/ folder in {checkpoint}; graspkit.pipeline.ranking)")  # fmt: skip
        if not (math.isfinite(rank_threshold) and 0.0 <= rank_threshold <= 1.0):
            raise ConfigError(f"method {name!r}: rank_threshold must lie in [0, 1], got {rank_threshold}")
        pipeline.rank_threshold = float(rank_threshold)
    if max_grasps is not None and (
        isinstance(max_grasps, bool) or not isinstance(max_grasps, (int, np.integer)) or max_grasps < 0
    ):
        raise ConfigError(f"method {name!r}: max_grasps must be an integer >= 0 (0 keeps every grasp), "
                          f"got {max_grasps!r}")  # fmt: skip
    pipeline.max_grasps = DEFAULT_MAX_GRASPS if max_grasps is None else int(max_grasps)
    uses_labels = "keypoints" in getattr(pipeline.detector, "consumes", ()) or bool(oracle_fields)
    labels = None
    if uses_labels:
        oracle = OracleMethod(OracleSettings(depth_margin=float(oracle_depth_margin)))
        labels = GroundTruthLabels(pipeline.representation, pipeline.gripper, oracle)
    elif oracle_depth_margin:
        raise ConfigError(
            f"method {name!r}: oracle_depth_margin={oracle_depth_margin} needs ground-truth labels "
            "(detector=oracle, oracle_fields or a ladder rung that uses them)"
        )
    info = {"checkpoint": str(checkpoint), "trained_normal_source": trained_with,
            "normal_source_override": normal_source, "detector_override": detector,
            "oracle_fields": oracle_fields, "oracle_radius": oracle_radius,
            "oracle_offsets": dict(getattr(pipeline, "oracle_offsets", {})),
            "collision_check": pipeline.collision_check, "approach_side": pipeline.approach_side,
            "depth_cue": pipeline.depth_cue, "footprint_tolerance": pipeline.footprint_tolerance,
            "top_k": pipeline.top_k,
            "score_threshold": pipeline.score_threshold,
            "nms_kernel": getattr(pipeline.detector, "nms_kernel", None),
            "ranker": getattr(pipeline, "ranker", None) is not None,
            "rank_threshold": getattr(pipeline, "rank_threshold", 0.0),
            "max_grasps": getattr(pipeline, "max_grasps", 0)}  # fmt: skip
    if labels is not None:
        info["labels"] = labels.describe()
    lever = [f"{k}{v:+g}" for k, v in getattr(pipeline, "oracle_offsets", {}).items()]
    lever += [f"depth_margin={oracle_depth_margin:g}"] if oracle_depth_margin else []
    lever += [f"collision_check={collision_check}"] if collision_check is not None else []
    lever += [f"approach_side={approach_side}"] if approach_side is not None else []
    lever += [f"depth_cue={depth_cue}"] if depth_cue is not None else []
    lever += [f"footprint_tolerance={footprint_tolerance:g}"] if footprint_tolerance is not None else []
    lever += [f"score_threshold={score_threshold:g}"] if score_threshold is not None else []
    lever += [f"top_k={top_k}"] if top_k is not None else []
    lever += [f"nms_kernel={nms_kernel}"] if nms_kernel is not None else []
    lever += [f"rank_threshold={rank_threshold:g}"] if rank_threshold is not None else []
    lever += [f"max_grasps={max_grasps}"] if max_grasps is not None and max_grasps != DEFAULT_MAX_GRASPS else []
    lever += ["ranker=off"] if use_ranker is False else []
    if ladder_info is not None:
        ladder_info["variant"] = ",".join(lever)
        info["ladder"] = ladder_info
        rung = {"ground_truth": "gt=all", "learned": "learned=all"}.get(ladder, f"learned={ladder}")
        name = f"{name}[{','.join([rung, *lever])}]"
    else:
        parts = [f"detector={detector}"] if detector is not None else []
        parts += [f"normal_source={normal_source}"] if normal_source is not None else []
        parts += ["oracle_fields=" + "+".join(oracle_fields)] if oracle_fields else []
        parts += lever
        if parts:  # a different pipeline: its own column in a comparison
            name = f"{name}[{','.join(parts)}]"
    return PipelineMethod(pipeline, name=name, info=info, labels=labels)


# ============================================================================================ depth
class DepthBaselineMethod:
    """A :class:`~graspkit.baselines.DepthGraspPipeline` as a :class:`GraspMethod`.

    ``consumes``: ``sensor_depth`` (``depth_source="sensor"``), ``gt_depth`` (``"gt"``) or ``rgb``
    (``"mono"``: the depth comes from the image).
    """

    _INPUT: ClassVar[dict[str, str]] = {"sensor": "sensor_depth", "gt": "gt_depth", "mono": "rgb"}

    def __init__(self, pipeline: Any, *, name: str, info: Mapping[str, Any] | None = None) -> None:
        self.pipeline = pipeline
        self.name = name
        self.consumes = (self._INPUT[pipeline.depth_source],)
        self.info = dict(info or {})

    def predict_grasps(self, batch: Mapping[str, Any]) -> list[GraspSet]:
        out = self.pipeline.predict(batch).grasps
        return [sort_best_first(g, f"method {self.name!r}, image {b}") for b, g in enumerate(out)]

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "consumes": list(self.consumes), "depth_source": self.pipeline.depth_source,
                **self.info}  # fmt: skip


# ============================================================================================ oracle
@dataclass(frozen=True)
class OracleSettings:
    """Options of :class:`OracleMethod` (lengths in metres).

    Attributes:
        n_samples, mu, n_rotations, opening_margin: the generator's antipodal sampling per object
            (:class:`graspkit.data.generate.GraspLabelConfig`).
        pregrasp_offset: the trial's pre-grasp distance; the open hand is checked for collisions
            at the grasp pose and at ``approach_checks`` evenly spaced points back to it.
        open_width: opening of the hand along the approach (``None`` = ``max_width``, as
            :class:`graspkit.sim.TrialConfig` with ``open_margin=None`` opens).
        approach_checks: number of poses checked along the approach (>= 1; the grasp pose is one).
        max_grasps: at most this many grasps are returned (best first).
        seed: seed of the sampling (the same scene and seed give the same grasps).
        verify: physics-verified labels (the default): the reachable grasps are executed best
            first on their object alone (:func:`graspkit.sim.verify_grasps`, the labeller's
            :data:`graspkit.sim.VERIFY_TRIAL`: lift and shake) and only those that held through
            the lift are returned: first the ones that also held through the shake (the verified
            labels), then the ones that slipped only while shaken (the evaluation's trial does not
            shake); ``False`` returns the analytic labels as before (format version 1's oracle).
        verify_budget: at most this many trials per scene (best first).
        verify_until: verification stops once this many grasps held (the protocols execute at most
            ``grasps_per_position`` = 5), so at most ``min(verify_until, max_grasps)`` are returned.
        max_approach_up_deg: the labeller's approach restriction
            (:class:`graspkit.data.generate.GraspLabelConfig`; ``None``: all round the contact axis).
        table_clearance: the labeller's table-clearing approaches (m, ``GraspLabelConfig``;
            ``None``: every approach of the arc, the oracle before 2026-12-23).
        depth_margin: m, ``>= 0``: the open hand pushed this much *deeper* along its approach
            (and half as much) must be collision-free as well, so only grasps that tolerate a
            contact found too far from the camera by up to ``depth_margin`` are kept (``0``: the
            grasp pose and the approach only, as before).
    """

    n_samples: int = 300
    mu: float = 0.5
    n_rotations: int = 8
    opening_margin: float = 0.01
    pregrasp_offset: float = 0.05
    open_width: float | None = None
    approach_checks: int = 3
    max_grasps: int = 100
    seed: int = 0
    verify: bool = True
    verify_budget: int = 60
    verify_until: int = 10
    max_approach_up_deg: float | None = 0.0
    table_clearance: float | None = 0.003
    depth_margin: float = 0.0


class OracleMethod:
    """Ground-truth grasps: the generator's antipodal labels on the true meshes (an upper bound).

    Per image: :func:`graspkit.data.generate.scene_grasps` samples antipodal grasps on every object's
    mesh (friction cone ``mu``) and keeps those clear of the table and the other objects at
    ``width + opening_margin``; then the *trial's* motion is checked — the hand opened to
    ``open_width`` must be collision-free (against the table and **every** object, the target
    included, as :class:`graspkit.sim.GraspTrialSim` fails any approach contact) at the grasp pose
    and along the approach back to ``pregrasp_offset``. That check uses the objects' convex parts
    (``batch["object_parts"]``, the shapes MuJoCo simulates, which bulge beyond the mesh where it is
    concave) when the batch has them, else the meshes.

    Score in ``[0, 1]`` = ``0.5 * (1 - z . n) / 2 + 0.5 * max(0, 1 - d / r)`` with ``z`` the
    approach, ``n`` the platform normal (top-down grasps score high), ``d`` the distance of the
    grasp centre from the object's centre of mass (its mesh's) and ``r`` the object's bounding
    radius (grasps near the centre of mass hold against gravity torque). Sorted best first, at most
    ``max_grasps``.

    Consumes ``gt_objects`` only.
    """

    consumes = ("gt_objects",)

    def __init__(self, settings: OracleSettings | None = None, *, name: str = "oracle") -> None:
        self.settings = settings or OracleSettings()
        s = self.settings
        if min(s.approach_checks, s.max_grasps, s.n_samples, s.n_rotations, s.verify_budget, s.verify_until) < 1:
            raise ConfigError(
                "oracle: approach_checks, max_grasps, n_samples, n_rotations, verify_budget, verify_until must be "
                f">= 1, got {s}"
            )
        if s.pregrasp_offset < 0:
            raise ConfigError(f"oracle: pregrasp_offset must be >= 0, got {s.pregrasp_offset}")
        if not (math.isfinite(s.depth_margin) and s.depth_margin >= 0):
            raise ConfigError(f"oracle: depth_margin must be a finite number >= 0 (m), got {s.depth_margin}")
        self.name = name
        self.gripper = ParallelJawGripper.panda()

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "consumes": list(self.consumes), **asdict(self.settings)}

    def predict_grasps(self, batch: Mapping[str, Any]) -> list[GraspSet]:
        for key in ("objects", "obstacles", "platform_normal"):
            if key not in batch:
                raise FieldError(f"method {self.name!r}: batch has no {key!r} (it consumes gt_objects)")
        out = []
        parts = batch.get("object_parts") or [None] * len(batch["objects"])
        for b, (objects, obstacles) in enumerate(zip(batch["objects"], batch["obstacles"], strict=True)):
            normal = np.asarray(batch["platform_normal"][b], dtype=np.float64)
            out.append(self.grasps_for_scene(objects, obstacles, normal, seed=self.settings.seed + b, parts=parts[b]))
        return out

    def grasps_for_scene(
        self,
        objects: Sequence[Any],
        obstacles: Sequence[tuple[Any, np.ndarray]],
        platform_normal: np.ndarray,
        seed: int,
        parts: Sequence[Sequence[Any]] | None = None,
    ) -> GraspSet:
        """Scored reachable antipodal grasps of ``objects`` (PlacedObject-like: ``.mesh``,
        ``.T_world_from_obj``) among ``obstacles``, base frame, best first; ``parts`` (convex parts
        per object, object frame) replace the meshes in the approach check."""
        s, g = self.settings, self.gripper
        grasps, index = self.reachable_grasps(objects, obstacles, seed, parts)
        if not len(grasps):
            return GraspSet(np.zeros((0, 4, 4)), np.zeros(0), "base", scores=np.zeros(0), contacts=np.zeros((0, 2, 3)),
                            gripper=g)  # fmt: skip
        com = np.stack([se3.transform_points(o.T_world_from_obj, np.asarray(o.mesh.center_mass)) for o in objects])
        radius = np.array([float(np.linalg.norm(o.mesh.extents)) / 2.0 for o in objects])
        d = np.linalg.norm(grasps.centers(g) - com[index], axis=-1)
        top_down = (1.0 - grasps.approach @ platform_normal) / 2.0
        scores = 0.5 * top_down + 0.5 * np.clip(1.0 - d / radius[index], 0.0, 1.0)
        ranked = sort_best_first(grasps.with_scores(scores), f"method {self.name!r}")
        if s.verify:
            order = np.argsort(-scores, kind="stable")  # the order of `ranked`
            shaken, lifted = self._held(objects, ranked, index[order], parts, seed)
            # shake-robust grasps first: scores mapped to [0.5, 1] and [0, 0.5), order kept within each
            s_kept = np.concatenate([0.5 + 0.5 * np.asarray(ranked.scores)[shaken],
                                     0.5 * np.asarray(ranked.scores)[lifted] * (1 - 1e-9)])  # fmt: skip
            ranked = ranked.subset(np.concatenate([shaken, lifted])).with_scores(s_kept)
        return ranked.subset(slice(0, s.max_grasps))

    def reachable_grasps(
        self,
        objects: Sequence[Any],
        obstacles: Sequence[tuple[Any, np.ndarray]],
        seed: int,
        parts: Sequence[Sequence[Any]] | None = None,
    ) -> tuple[GraspSet, np.ndarray]:
        """The antipodal grasps of ``objects`` that are clear of the scene and reachable along the
        trial's approach (class docstring), unscored, and the index ``(N,)`` of each one's object."""
        from graspkit.data.generate import GraspLabelConfig, scene_grasps
        from graspkit.data.labels import collision_free_mask

        s, g = self.settings, self.gripper
        if len(obstacles) != 1:
            raise FieldError(f"method {self.name!r}: expected one obstacle (the table), got {len(obstacles)}")
        table = obstacles[0][0]
        cfg = GraspLabelConfig(n_samples=s.n_samples, mu=s.mu, n_rotations=s.n_rotations,
                               opening_margin=s.opening_margin, max_approach_up_deg=s.max_approach_up_deg,
                               table_clearance=s.table_clearance, verify=False)  # fmt: skip
        grasps, index, free = scene_grasps(objects, g, cfg, table, np.random.default_rng(seed))
        keep = np.flatnonzero(free)
        grasps, index = grasps.subset(keep), index[keep]
        if len(grasps):
            scene = [(obstacles[0][0], np.asarray(obstacles[0][1], dtype=np.float64))]
            if parts is None:
                scene += [(o.mesh, o.T_world_from_obj) for o in objects]
            else:
                scene += [(p, o.T_world_from_obj) for o, ps in zip(objects, parts, strict=True) for p in ps]
            opening = g.max_width if s.open_width is None else min(float(s.open_width), g.max_width)
            ok = np.ones(len(grasps), dtype=bool)
            deeper = [-s.depth_margin, -s.depth_margin / 2.0] if s.depth_margin > 0 else []
            for t in [*np.linspace(0.0, s.pregrasp_offset, s.approach_checks), *deeper]:
                T_back = np.eye(4)
                T_back[2, 3] = -t  # along -approach, in the gripper frame
                moved = GraspSet(se3.pose_compose(grasps.poses, T_back), grasps.widths, "base")
                ok[ok] &= collision_free_mask(moved.subset(np.flatnonzero(ok)), scene, g, opening=opening)
            grasps, index = grasps.subset(np.flatnonzero(ok)), index[ok]
        return grasps, index

    def _held(
        self, objects: Sequence[Any], ranked: GraspSet, index: np.ndarray, parts: Any, seed: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Indices (best first) of the ``ranked`` grasps that held their object alone through lift
        and shake, and of those that held through the lift but slipped while shaken; at most
        ``verify_budget`` tried, in chunks, until ``min(verify_until, max_grasps)`` held through both."""
        from graspkit.data.objects import physical_properties
        from graspkit.sim import convex_parts, verify_grasps
        from graspkit.sim.grasp_trial import TrialOutcome
        from graspkit.sim.verify import OUTCOME_CODES

        s = self.settings
        held: list[int] = []
        lifted: list[int] = []
        n = min(len(ranked), s.verify_budget)
        want = min(s.verify_until, s.max_grasps)
        chunk = want
        for lo in range(0, n, chunk):
            idx = np.arange(lo, min(lo + chunk, n))
            for k in np.unique(index[idx]):
                sel = idx[index[idx] == k]
                o = objects[k]
                model = getattr(o, "model", None)
                codes = verify_grasps(
                    o.mesh, o.T_world_from_obj, np.asarray(ranked.poses)[sel], np.asarray(ranked.widths)[sel],
                    parts=convex_parts(o.mesh) if parts is None else parts[k],
                    mass=None if model is None else physical_properties(model).mass, seeds=[seed + int(i) for i in sel],
                )  # fmt: skip
                held += [int(i) for i in sel[codes == 0]]
                lifted += [int(i) for i in sel[codes == OUTCOME_CODES[TrialOutcome.SLIPPED_SHAKE]]]
            if len(held) >= want:
                break
        return np.sort(np.asarray(held, dtype=np.int64)), np.sort(np.asarray(lifted, dtype=np.int64))


# ============================================================================================ building
def model_path_option(name: str) -> str | None:
    """The option of registered method ``name`` that names its model directory
    (:data:`MODEL_PATH_OPTIONS`), or None for a method without a trained model."""
    from graspkit.registry import get_registry

    params = inspect.signature(get_registry().get("method", name).factory).parameters
    return next((k for k in MODEL_PATH_OPTIONS if k in params), None)


def build_method(name: str, options: Mapping[str, Any] | None = None, models: Mapping[str, Any] | None = None) -> Any:
    """Build registered method ``name`` with ``options``; a null model-path option
    (:data:`MODEL_PATH_OPTIONS`) is filled from ``models[name]`` when that is set.

    Raises:
        ConfigError: unknown method or option, or a learned method without a model (naming the
            command that makes one).
    """
    from graspkit.registry import get_registry

    reg = get_registry()
    if name not in reg.names("method"):
        raise ConfigError(f"unknown method {name!r}; registered methods: {reg.names('method') or 'none'}")
    opts = dict(options or {})
    key, path = model_path_option(name), (models or {}).get(name)
    if key is not None and opts.get(key) is None and path is not None:
        opts[key] = str(path)
    method = reg.get("method", name).factory(**opts)
    if not isinstance(method, GraspMethod):
        raise ConfigError(f"method {name!r}: its factory returned {type(method).__name__}, not a GraspMethod")
    _check_inputs(method.consumes, f"method {name!r}")
    return method

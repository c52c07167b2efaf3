"""`GraspPipeline`: RGB -> detector -> normal source -> crops -> head -> representation decode.

Data flow (MonoGraspNet: Zhai et al., "MonoGraspNet: 6-DoF Grasping with a Single RGB Image")::

    image (B,3,H,W) --detector--> keypoints p (K,2) px + scores
                    --normal_source--> normal map (B,3,H,W) (camera frame, OpenCV, outward)
    [image || normals] --crops (radius r, RoI Align to S x S)--> (K, 3 + c, S, S)
                    --head (on a backbone)--> the representation's remaining fields
    fields (p from the detector, n_x = -normal at p, the rest from the head)
                    --representation.decode(K, T_base_from_cam, platform normal, gripper)-->
    GraspSet per image, base frame, scored by the detector.

Field provision (checked when the pipeline is composed) goes by *role*
(:mod:`graspkit.core.interfaces`), never by field name: the detector provides the field whose
role is ``"keypoint"`` (MonoGraspNet's ``p``), a normal source that produces normals the field
whose role is ``"closing_direction"`` (minus the outward normal at the keypoint: MonoGraspNet's
``n_x = -v*``), and the head regresses every other field. With ``normal_source=none`` the head
regresses the closing direction itself and the crops have 3 channels; with a normal source built
with ``closing_direction=False`` (:mod:`graspkit.components.normals`) the head regresses it too,
reading the normals only as input channels. A representation field nothing covers, or one both
the head and another component claim, is a :class:`ConfigError` at compose time.

Batches are dicts as produced by :class:`graspkit.data.dataset.GraspSceneDataset` /
:func:`~graspkit.data.dataset.collate_grasp_scenes`: ``image (B,3,H,W)`` in [0, 1], ``K (B,3,3)``,
``T_base_from_cam (B,4,4)``, plus what a component consumes (``depth``, ``normals``, ``keypoints``...).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, PositiveInt
from torch import Tensor, nn

from graspkit.components.crops import keypoint_crops, sample_at_pixels
from graspkit.components.dense import plane_depth_at_keypoints
from graspkit.components.layers import eval_mode
from graspkit.components.plane import plane_depth_map
from graspkit.config.schema import ComponentConfig
from graspkit.core import CameraIntrinsics, CodecContext, GraspSet, ParallelJawGripper, Representation, se3
from graspkit.core.errors import ConfigError, FieldError, format_indices
from graspkit.core.interfaces import Detector, GeometryHead, NormalSource, fields_for_roles, provided_roles
from graspkit.pipeline.oracle import GROUND_TRUTH_DROP, ground_truth_fields
from graspkit.pipeline.selection import (
    closing_region_counts,
    cloud_collision_mask,
    other_contact_counts,
    parse_collision_check,
    surface_points,
    table_collision_mask,
)
from graspkit.registry import get_registry

Batch = Mapping[str, Any]
ApproachSide = Literal["predicted", "camera", "ray"]
APPROACH_SIDES: tuple[str, ...] = get_args(ApproachSide)
"""Values of the pipeline's ``approach_side`` option (:data:`ApproachSide`): ``predicted`` decodes
the fields as the head gives them; ``camera`` replaces each grasp by its mirror about the closing axis where the mirror
approaches more along the camera's viewing direction (the representation's ``camera_side``, e.g.
:meth:`graspkit_monograsp.MonoGraspRepresentation.camera_side`: ``phi`` or ``pi - phi``), so a head
trained with mirror-symmetric angles (``head.options.mirror_angles``) needs to predict only the
tilt, not the side; ``ray`` keeps the mirror whose approach is closer to perpendicular to the
viewing ray through the keypoint (the representation's ``ray_side``), so a depth error along that ray
moves the hand along its fingers' breadth more than along its approach."""
SIDE_METHODS = {"camera": "camera_side", "ray": "ray_side"}
"""The representation method each mirror-choosing ``approach_side`` calls."""
DEPTH_CUES = ("none", "footprint_oracle", "footprint_oracle_nearer")
"""Values of the pipeline's ``depth_cue`` option: ``none`` decodes the head's depth; ``footprint_oracle``
replaces a detection's depth by its footprint on the known table (:mod:`graspkit.pipeline.footprint`)
where the two agree within ``footprint_tolerance``, with the objects' mask taken from the batch's
ground-truth depth (``depth``; :func:`~graspkit.pipeline.footprint.foreground_from_depth`): a
diagnostic of what a predicted foreground mask would be worth (README, "Diagnosis ladder": measured, it
does not help); ``footprint_oracle_nearer`` takes the footprint only where it is also nearer the camera
than the head's depth (:func:`~graspkit.pipeline.footprint.combine_depths` ``nearer_only``)."""
PIPELINE_HEAD_ARGS = ("fields", "max_width", "backbone", "in_chans", "backbone_kwargs")
"""Head factory arguments the pipeline fills in (from the representation, gripper, backbone group
and normal source); a head plugin's factory must accept them as keywords."""


class CropConfig(BaseModel):
    """Keypoint crops: window radius ``r`` px (window ``2r+1``), output side ``size`` px, border rule."""

    model_config = ConfigDict(extra="forbid")
    radius: PositiveInt = 24
    size: PositiveInt = 112
    border: str = Field("clip", pattern="^(clip|pad)$")


class PipelineConfig(BaseModel):
    """Which registered component fills each slot, and the pipeline's own settings."""

    model_config = ConfigDict(extra="forbid")
    representation: ComponentConfig
    detector: ComponentConfig
    normal_source: ComponentConfig
    head: ComponentConfig
    backbone: ComponentConfig
    crop: CropConfig = Field(default_factory=CropConfig)
    top_k: PositiveInt = 50
    score_threshold: float = Field(0.1, ge=0.0, le=1.0)
    collision_check: str = "none"
    approach_side: ApproachSide = "predicted"
    surface_stride: PositiveInt = 4
    min_height: float = Field(0.005, ge=0.0)
    min_support: int = Field(1, ge=0)

    def model_post_init(self, _: Any) -> None:
        for slot in ("representation", "detector", "normal_source", "head", "backbone"):
            getattr(self, slot).check(slot)


@dataclass
class Prediction:
    """What :meth:`GraspPipeline.predict` returns for a batch of ``B`` images.

    Attributes:
        grasps: ``B`` GraspSets in the base frame, scored by the detector (in its order, best first),
            or with a :attr:`GraspPipeline.ranker` by the ranker's ``P(success)``, sorted best first.
        keypoints: ``B`` tensors ``(K_b, 2)`` px of the detections that were decoded (row ``i`` is
            grasp ``i``'s).
        fields: ``B`` dicts of the decoded fields ``(K_b, ...)``.
        dropped: ``B`` dicts ``reason -> count`` of detections not decoded (e.g. degenerate
            closing axes); nothing is dropped silently.
        normals: ``(B, 3, H, W)`` normal map used (``None`` for ``normal_source=none``).
    """

    grasps: list[GraspSet]
    keypoints: list[Tensor]
    fields: list[dict[str, Tensor]]
    dropped: list[dict[str, int]] = field(default_factory=list)
    normals: Tensor | None = None
    rank_features: list[np.ndarray] | None = None
    """``B`` arrays ``(K_b, F)`` of :data:`graspkit.pipeline.ranking.RANK_FEATURES` of the decoded
    grasps (with a :attr:`GraspPipeline.ranker` or :attr:`GraspPipeline.collect_rank_features`)."""


OFFSET_ROLES = ("depth", "width")
"""Field roles :func:`check_oracle_offsets` accepts (metric scalars with a plain range)."""

OFFSET_DROP = "oracle_offset"
"""``Prediction.dropped`` reason of a detection whose perturbed ground truth left its field's range."""


def check_oracle_offsets(
    offsets: Mapping[str, float] | None, representation: Representation, oracle_fields: Sequence[str]
) -> dict[str, float]:
    """``offsets`` (``{field: offset}``, m) checked for :class:`GraspPipeline`'s ``oracle_offsets``:
    each field is a depth or width field (by role, :data:`OFFSET_ROLES`) of ``representation``
    taken from ground truth (``oracle_fields``), each offset finite. The pipeline adds the offset
    to that ground truth at every detection, a perturbed oracle that measures how much error of one
    field the grasps take: ``{"d": 0.005}`` puts every contact 5 mm deeper along its pixel ray
    (camera z, so farther from the camera), ``{"w": -0.002}`` closes every width by 2 mm. A
    perturbed value outside its field's range (depth <= 0, width outside ``[0, max_width]``) is
    dropped and counted (``Prediction.dropped["oracle_offset"]``), never clipped.

    Raises:
        ConfigError: a field not taken from ground truth, not a depth / width field, or an offset
            not finite.
    """
    out = {str(k): v for k, v in dict(offsets or {}).items()}
    roles = {f.name: f.role for f in representation.fields}
    bad = sorted(k for k in out if k not in oracle_fields or roles.get(k) not in OFFSET_ROLES)
    if bad:
        allowed = [n for n in oracle_fields if roles.get(n) in OFFSET_ROLES]
        raise ConfigError(
            f"oracle_offsets: {bad} are not depth or width fields taken from ground truth (oracle_fields "
            f"{list(oracle_fields)}; those that take an offset: {allowed}): an offset perturbs a field's ground truth"
        )
    for k, v in out.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"oracle_offsets[{k!r}]: expected a finite number, got {v!r}")
    return {k: float(v) for k, v in out.items()}


class GraspPipeline(nn.Module):
    """Detector -> normal source -> crops -> head -> representation (see module docstring)."""

    def __init__(
        self,
        representation: Representation,
        detector: Detector,
        normal_source: NormalSource,
        head: GeometryHead,
        *,
        crop: CropConfig | None = None,
        top_k: int = 50,
        score_threshold: float = 0.1,
        gripper: ParallelJawGripper | None = None,
        oracle_fields: Sequence[str] = (),
        oracle_radius: float = 4.0,
        oracle_offsets: Mapping[str, float] | None = None,
        collision_check: str = "none",
        approach_side: str = "predicted",
        pregrasp_offset: float = 0.05,
        table_height: float = 0.0,
        surface_stride: int = 4,
        min_height: float = 0.005,
        min_support: int = 1,
        depth_cue: str = "none",
        footprint_tolerance: float = 0.03,
        footprint_gap: int = 2,
    ) -> None:
        super().__init__()
        self.representation = representation
        self.detector = detector
        self.normal_source = normal_source
        self.head = head
        self.crop = crop or CropConfig()
        self.top_k = int(top_k)
        self.score_threshold = float(score_threshold)
        self.gripper = gripper or ParallelJawGripper.panda()
        for slot, component, protocol in (
            ("detector", detector, Detector),
            ("normal_source", normal_source, NormalSource),
            ("head", head, GeometryHead),
        ):
            if not isinstance(component, protocol):
                raise ConfigError(
                    f"{slot}: {type(component).__name__} does not satisfy graspkit.core.interfaces.{protocol.__name__}"
                )
        self.provided_by_role = provided_by_role(representation, detector, normal_source)
        self.provided = set(self.provided_by_role.values())
        self.width_fields = tuple(fields_for_roles(representation, ["width"]).values())
        check_coverage(representation, self.provided, tuple(head.field_names))
        want = 3 + int(normal_source.out_channels)
        if head.in_chans != want:
            raise ConfigError(f"head takes {head.in_chans}-channel crops but RGB + normal_source gives {want} channels")
        twice = sorted(set(head.field_names) & self.provided)
        if twice:
            raise ConfigError(
                f"fields {twice} are regressed by the head and provided by the detector / normal source "
                f"({type(normal_source).__name__} provides roles {list(provided_roles(normal_source))}): a head "
                "that regresses n_x needs a normal source with closing_direction=false (or none), one without it "
                "a normal source with closing_direction=true"
            )
        names = [f.name for f in representation.fields]
        roles = fields_for_roles(representation, ["keypoint", "depth", "closing_direction"])
        keypoint = roles.get("keypoint")
        bad = [f for f in oracle_fields if f not in names or f == keypoint]
        if bad:
            raise ConfigError(
                f"oracle_fields: {bad} are not fields of representation {representation.name!r} that a detection "
                f"carries (choices: {[n for n in names if n != keypoint]}; the keypoint {keypoint} is the "
                "detector's: use detector=oracle)"
            )
        self.dense_oracle = {"depth_field": roles.get("depth"), "closing_field": roles.get("closing_direction")}
        if oracle_radius < 0:
            raise ConfigError(f"oracle_radius: must be >= 0 px, got {oracle_radius}")
        self.oracle_fields = tuple(dict.fromkeys(oracle_fields))
        self.oracle_radius = float(oracle_radius)
        self.oracle_offsets = check_oracle_offsets(oracle_offsets, representation, self.oracle_fields)
        self.checks = parse_collision_check(collision_check)
        if "height" in self.checks and not {"keypoint", "depth"} <= set(roles):
            raise ConfigError(
                f"collision_check={collision_check!r}: the height check needs the representation's keypoint and "
                f"depth fields (roles), {representation.name!r} has {sorted(roles)}"
            )
        if pregrasp_offset < 0:
            raise ConfigError(f"pregrasp_offset: must be >= 0 m, got {pregrasp_offset}")
        if "depth" in self.checks and not (self.dense_head and getattr(head, "depth_fields", ())):
            raise ConfigError(
                f"collision_check={collision_check!r}: the depth check needs a head that predicts a dense depth "
                f"map (head=dense with a depth field); {type(head).__name__} does not"
            )
        if int(surface_stride) < 1 or min_height < 0 or int(min_support) < 0:
            raise ConfigError(
                f"surface_stride >= 1 px, min_height >= 0 m and min_support >= 0 points: got {surface_stride}, "
                f"{min_height}, {min_support}"
            )
        self.collision_check = collision_check
        self.approach_side = approach_side
        self.pregrasp_offset = float(pregrasp_offset)
        self.table_height = float(table_height)
        self.surface_stride = int(surface_stride)
        self.min_height = float(min_height)
        self.min_support = int(min_support)
        if depth_cue not in DEPTH_CUES:
            raise ConfigError(f"depth_cue: expected one of {list(DEPTH_CUES)}, got {depth_cue!r}")
        if depth_cue != "none":
            if self.dense_oracle["depth_field"] is None:
                raise ConfigError(f"depth_cue={depth_cue!r}: representation {representation.name!r} has no depth field")
            if self.dense_oracle["depth_field"] in self.oracle_fields:
                raise ConfigError(f"depth_cue={depth_cue!r}: the depth field {self.dense_oracle['depth_field']!r} is "
                                  "already taken from ground truth (oracle_fields / ladder)")  # fmt: skip
        if not (math.isfinite(footprint_tolerance) and footprint_tolerance >= 0) or int(footprint_gap) < 0:
            raise ConfigError(f"footprint_tolerance >= 0 m and footprint_gap >= 0 px: got {footprint_tolerance}, "
                              f"{footprint_gap}")  # fmt: skip
        self.depth_cue = depth_cue
        self.footprint_tolerance = float(footprint_tolerance)
        self.footprint_gap = int(footprint_gap)
        self.ranker = None
        self.collect_rank_features = False
        """Fill :attr:`Prediction.rank_features` even without a ranker (its training data)."""
        self.rank_threshold = 0.0
        """With a :attr:`ranker`: grasps whose ``P(success)`` is below this are dropped (counted as
        ``low_rank``), so a selection that ignores the scores (the clutter protocol executes the grasp
        nearest the camera) picks among the likely ones; ``0`` keeps every grasp."""
        self.max_grasps = 0
        """At most this many grasps per image are returned, best first (by the :attr:`ranker`'s
        ``P(success)`` after :attr:`rank_threshold`, else by the detector's score; the rest counted
        as ``beyond_max_grasps``), so a selection that ignores the scores (the clutter protocol's
        nearest grasp) picks among the ``max_grasps`` likeliest; ``0`` returns every grasp. A
        protocol that executes the method's first ``n <= max_grasps`` grasps in its order (the
        single-object protocol's ``select=top``) runs the same trials with or without it."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "ranker":  # the property's setter, not nn.Module's child-module registration
            object.__setattr__(self, name, value)
        else:
            super().__setattr__(name, value)

    @property
    def ranker(self) -> Any:
        """A :class:`graspkit.pipeline.ranking.GraspRanker` (MLP), a
        :class:`~graspkit.pipeline.ranking.TreeRanker` or None (settable). With one, each decoded
        grasp's score is the ranker's ``P(success)`` of its :data:`~graspkit.pipeline.ranking.RANK_FEATURES`
        and their image-relative twins (``score_image`` of the image's grasps) instead of the
        detector's heatmap score (:func:`~graspkit.pipeline.checkpoint.load_pipeline` attaches the
        model directory's ``ranker/``). It is kept outside the module tree: not in
        :meth:`state_dict` (it has its own files), not moved or cast by ``.to()``; it runs on the CPU
        in float64."""
        return self.__dict__.get("_ranker")

    @ranker.setter
    def ranker(self, value: Any) -> None:
        from graspkit.pipeline.ranking import GraspRanker, TreeRanker

        if value is not None and not isinstance(value, (GraspRanker, TreeRanker)):
            raise ConfigError(f"ranker: expected a GraspRanker, a TreeRanker or None, got {type(value).__name__}")
        self.__dict__["_ranker"] = value

    @property
    def approach_side(self) -> str:
        """:data:`APPROACH_SIDES`: how the decoded grasps' side of the closing axis is chosen; settable
        (a ConfigError for an unknown value, or ``camera`` with a representation that has no
        ``camera_side``)."""
        return self._approach_side

    @approach_side.setter
    def approach_side(self, value: str) -> None:
        if value not in APPROACH_SIDES:
            raise ConfigError(f"approach_side: expected one of {list(APPROACH_SIDES)}, got {value!r}")
        method = SIDE_METHODS.get(value)
        if method is not None and not callable(getattr(self.representation, method, None)):
            raise ConfigError(
                f"approach_side={value!r}: representation {self.representation.name!r} has no "
                f"{method}(fields, context) to choose between mirror approaches; use approach_side='predicted'"
            )
        self._approach_side = value

    # ------------------------------------------------------------------ composition
    @classmethod
    def from_config(cls, cfg: PipelineConfig, gripper: ParallelJawGripper | None = None) -> GraspPipeline:
        """Build every component through the registry and compose (coverage checked)."""
        reg = get_registry()
        gripper = gripper or ParallelJawGripper.panda()
        rep = cfg.representation.build("representation")
        detector = reg.create("detector", cfg.detector.name, **cfg.detector.options)
        normals = reg.create("normal_source", cfg.normal_source.name, **cfg.normal_source.options)
        provided = set(provided_by_role(rep, detector, normals).values())
        head_fields = [f for f in rep.fields if f.name not in provided]
        if not head_fields:
            raise ConfigError(f"representation {rep.name!r}: every field is provided; the head has no work")
        backbone_kwargs = {k: v for k, v in cfg.backbone.options.items() if k not in ("in_chans", "model_name")}
        if cfg.backbone.name == "timm" and "model_name" in cfg.backbone.options:
            raise ConfigError(
                "backbone=timm: give the model as backbone.options.model_name is not supported; "
                "use a preset name or register a backbone"
            )
        # the pipeline supplies these head arguments itself (the config node of a head lists its
        # factory's defaults for them, which the backbone group and normal source override)
        head_options = {k: v for k, v in cfg.head.options.items() if k not in PIPELINE_HEAD_ARGS}
        head = reg.create(
            "head",
            cfg.head.name,
            fields=head_fields,
            max_width=gripper.max_width,
            backbone=cfg.backbone.name,
            in_chans=3 + int(normals.out_channels),
            backbone_kwargs=backbone_kwargs or None,
            **head_options,
        )
        return cls(
            rep,
            detector,
            normals,
            head,
            crop=cfg.crop,
            top_k=cfg.top_k,
            score_threshold=cfg.score_threshold,
            gripper=gripper,
            collision_check=cfg.collision_check,
            approach_side=cfg.approach_side,
            surface_stride=cfg.surface_stride,
            min_height=cfg.min_height,
            min_support=cfg.min_support,
        )

    # ------------------------------------------------------------------ per-keypoint fields
    def normal_maps(self, batch: Batch) -> dict[str, Tensor]:
        """The normal source's outputs for the batch (``{}`` for ``none``)."""
        if not self.normal_source.produces:
            return {}
        return self.normal_source(batch)

    @property
    def dense_head(self) -> bool:
        """The head reads whole images (``input_kind == "image"``, e.g. the dense head), not crops."""
        return getattr(self.head, "input_kind", "crops") == "image"

    @staticmethod
    def head_input(image: Tensor, normal_out: Mapping[str, Tensor]) -> Tensor:
        """``(B, 3 + c, H, W)``: the image and the normal source's channels, what the head reads."""
        if "normals" not in normal_out:
            return image
        return torch.cat([image, normal_out["normals"].to(image.dtype)], dim=1)

    def dense_maps(self, batch: Batch, normal_out: Mapping[str, Tensor] | None = None) -> dict[str, Tensor]:
        """A dense head's field maps for the batch (:meth:`DenseFieldHead.forward`: RGB || normals
        and the table-plane depth in, ``{name: (B, *shape, h, w)}`` out)."""
        normal_out = self.normal_maps(batch) if normal_out is None else normal_out
        return self.head(self.head_input(batch["image"], normal_out), self.plane_depth(batch))

    def keypoint_fields(
        self,
        batch: Batch,
        keypoints: Tensor,
        batch_index: Tensor,
        normal_out: Mapping[str, Tensor] | None = None,
        dense_out: Mapping[str, Tensor] | None = None,
    ) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        """Fields of the representation at ``keypoints (K, 2)`` px of images ``batch_index (K,)``
        (``dense_out``: a dense head's maps of this batch, :meth:`dense_maps`, computed here when
        not given).

        Returns:
            ``(fields, head_outputs)``: every representation field ``(K, ...)`` and the head's
            raw outputs (what its loss compares with targets). Differentiable in the head's and
            the normal network's parameters.
        """
        image = batch["image"]
        normal_out = self.normal_maps(batch) if normal_out is None else normal_out
        if self.dense_head:  # one pass over the image, read at the keypoints
            maps_out = self.dense_maps(batch, normal_out) if dense_out is None else dense_out
            at_kp = plane_depth_at_keypoints(batch, keypoints.to(image.dtype), batch_index, height=self.table_height)
            head_out = self.head.at_pixels(maps_out, keypoints.to(image.dtype), batch_index, at_kp)
        else:
            crops = keypoint_crops(self.head_input(image, normal_out), keypoints, batch_index, radius=self.crop.radius,
                                   out_size=self.crop.size, border=self.crop.border)  # fmt: skip
            head_out = self.head(crops)
        fields: dict[str, Tensor] = dict(head_out)
        names = {f.name for f in self.representation.fields}
        by_role = self.provided_by_role
        if "keypoint" in by_role:
            fields[by_role["keypoint"]] = keypoints.to(image.dtype)
        if "closing_direction" in by_role:
            n = sample_at_pixels(normal_out["normals"], keypoints, batch_index)
            fields[by_role["closing_direction"]] = -torch.nn.functional.normalize(n, dim=-1, eps=1e-12)
        return {k: v for k, v in fields.items() if k in names}, head_out

    def plane_depth(self, batch: Batch) -> Tensor:
        """``(B, 1, H, W)`` z-depth (m) of the known table plane at every pixel of the batch's images
        (:func:`graspkit.components.plane.plane_depth_map`; ``platform_normal`` of the batch, else
        ``+z``, at ``table_height``)."""
        image = batch["image"]
        normal = batch.get("platform_normal")
        n = None if normal is None else torch.as_tensor(normal).to(image.device)
        depth, _ = plane_depth_map(torch.as_tensor(batch["K"]).to(image.device),
                                   torch.as_tensor(batch["T_base_from_cam"]).to(image.device),
                                   tuple(image.shape[-2:]), normal=n, height=self.table_height)  # fmt: skip
        return depth.to(image.dtype)

    # ------------------------------------------------------------------ inference
    channels_last: bool = True
    """Whether :meth:`predict` runs the networks in channels-last (NHWC) memory format: the
    modules' 4-D weights and the batch image are converted (once for the modules). oneDNN's
    convolutions and the per-pixel normalisation over channels run faster on it (bundled model,
    240x320, CPU, 1 thread: 155 -> 131 ms with normals, 86 -> 72 ms without;
    ``benchmarks/infer_latency.py --contiguous`` for the other); results are the same up to
    float32 rounding (max 8e-7 m in the bundled scene's grasp poses). ``False``: NCHW as trained."""

    def _memory_format(self, image: Tensor) -> Tensor:
        if not self.channels_last or image.dim() != 4:
            return image
        if not getattr(self, "_channels_last_done", False):
            self.to(memory_format=torch.channels_last)
            self._channels_last_done = True
        return image.contiguous(memory_format=torch.channels_last)

    @torch.no_grad()
    def predict(self, batch: Batch) -> Prediction:
        """Grasps for every image of ``batch`` (eval mode, no autograd; see :attr:`channels_last`)."""
        with eval_mode(self):
            image = self._memory_format(batch["image"])
            batch = {**batch, "image": image}
            detect_kw: dict[str, Any] = {"top_k": self.top_k, "threshold": self.score_threshold}
            if set(self.detector.consumes) - {"image"}:
                detect_kw["batch"] = batch
            dets = self.detector.detect(image, **detect_kw)
            kps = [d.keypoints.to(image.device, image.dtype) for d in dets]
            idx = torch.cat(
                [torch.full((len(k),), b, dtype=torch.long, device=image.device) for b, k in enumerate(kps)]
            )
            all_kp = torch.cat(kps) if kps else image.new_zeros((0, 2))
            normal_out = self.normal_maps(batch)
            dense_out = self.dense_maps(batch, normal_out) if self.dense_head else None
            fields, _ = self.keypoint_fields(batch, all_kp, idx, normal_out, dense_out)
            ranking = self.ranker is not None or self.collect_rank_features
            dense_depth_map = dense_out is not None and bool(getattr(self.head, "depth_fields", ()))
            with_surface = "depth" in self.checks or (ranking and dense_depth_map)
            surfaces = self.predicted_surfaces(batch, dense_out) if with_surface else None
            has_normal = self.normal_at_keypoints(normal_out, all_kp, idx)
            has_truth = in_range = None
            if self.oracle_fields:  # the diagnosis ladder: these fields from ground truth
                truth, has_truth = ground_truth_fields(batch, all_kp, idx, self.oracle_fields,
                                                       radius=self.oracle_radius, **self.dense_oracle)  # fmt: skip
                fields.update({k: v.to(fields[k].dtype if k in fields else v.dtype) for k, v in truth.items()})
                if self.oracle_offsets:  # a perturbed oracle: how much error of a field the grasps take
                    in_range = self.offset_fields(fields)
                if self.dense_oracle["closing_field"] in self.oracle_fields:
                    has_normal = None
            if self.depth_cue != "none":  # the footprint on the table where it agrees with the head
                name = self.dense_oracle["depth_field"]
                fields[name] = self.footprint_depths(batch, all_kp, idx, fields[name])
            dense_depth = self.dense_depth_around(batch, dense_out, all_kp, idx) if ranking else None
            out = Prediction(grasps=[], keypoints=[], fields=[], dropped=[], normals=normal_out.get("normals"),
                             rank_features=[] if ranking else None)  # fmt: skip
            for b, det in enumerate(dets):
                sel = idx == b
                f_b = {k: v[sel].double().cpu().numpy() for k, v in fields.items()}
                ctx = context_from_batch(batch, b, self.gripper)
                n_b = int(sel.sum())
                normal_ok = np.ones(n_b, dtype=bool) if has_normal is None else has_normal[sel].cpu().numpy()
                with_truth = np.ones(n_b, dtype=bool) if has_truth is None else has_truth[sel].cpu().numpy()
                with_range = np.ones(n_b, dtype=bool) if in_range is None else in_range[sel].cpu().numpy()
                with_normal = normal_ok & with_truth & with_range
                # n_x is undefined where the normal map has no normal: those are dropped, counted
                sub_keep, dropped = self.decodable({k: v[with_normal] for k, v in f_b.items()}, ctx)
                keep = np.zeros(n_b, dtype=bool)
                keep[np.flatnonzero(with_normal)[sub_keep]] = True
                if has_normal is not None:
                    dropped["no_normal"] = int((~normal_ok & with_truth & with_range).sum())
                if has_truth is not None:
                    dropped[GROUND_TRUTH_DROP] = int((~with_truth).sum())
                if in_range is not None:
                    dropped[OFFSET_DROP] = int((with_truth & ~with_range).sum())
                f_b = {k: v[keep] for k, v in f_b.items()}
                if self.approach_side in SIDE_METHODS and keep.any():  # one member of each mirror pair
                    f_b = getattr(self.representation, SIDE_METHODS[self.approach_side])(f_b, ctx)
                grasps = self.representation.decode(f_b, ctx).with_scores(det.scores.double().cpu().numpy()[keep])
                if self.collision_check != "none":  # reject grasps into the known / predicted geometry
                    free, hits = self.collision_free(grasps, ctx, None if surfaces is None else surfaces[b], f_b)
                    dropped.update(hits)
                    keep[np.flatnonzero(keep)[~free]] = False
                    f_b = {k: v[free] for k, v in f_b.items()}
                    grasps = grasps.subset(np.flatnonzero(free))
                kp_b = kps[b][torch.as_tensor(keep, device=image.device)]
                if out.rank_features is not None:
                    from graspkit.pipeline.ranking import rank_features

                    dd = None if dense_depth is None else dense_depth[sel.cpu().numpy()][keep]
                    feats = rank_features(grasps, f_b, np.asarray(grasps.scores), ctx, self.gripper,
                                          table_height=self.table_height, dense_depth=dd,
                                          surface=None if surfaces is None else surfaces[b],
                                          pregrasp_offset=self.pregrasp_offset)  # fmt: skip
                    if self.ranker is not None:  # scored by P(success), best first
                        prob = self.ranker.score_image(feats)
                        order = np.argsort(-prob, kind="stable")
                        if self.rank_threshold > 0:
                            dropped["low_rank"] = int((prob < self.rank_threshold).sum())
                            order = order[prob[order] >= self.rank_threshold]
                        grasps = grasps.with_scores(prob).subset(order)
                        f_b = {k: v[order] for k, v in f_b.items()}
                        feats = feats[order]
                        kp_b = kp_b[torch.as_tensor(order, device=image.device)]
                    out.rank_features.append(feats)
                if 0 < self.max_grasps < len(grasps):  # best first either way: keep the head of the list
                    dropped["beyond_max_grasps"] = len(grasps) - self.max_grasps
                    keep_n = np.arange(self.max_grasps)
                    grasps = grasps.subset(keep_n)
                    f_b = {k: v[keep_n] for k, v in f_b.items()}
                    kp_b = kp_b[: self.max_grasps]
                    if out.rank_features is not None:
                        out.rank_features[-1] = out.rank_features[-1][keep_n]
                out.grasps.append(grasps)
                out.keypoints.append(kp_b)
                out.fields.append({k: torch.as_tensor(v) for k, v in f_b.items()})
                out.dropped.append(dropped)
            return out

    def dense_depth_around(
        self, batch: Batch, dense_out: Mapping[str, Tensor] | None, keypoints: Tensor, batch_index: Tensor
    ) -> np.ndarray | None:
        """``(K, len(SPREAD_OFFSETS_PX))`` m: the dense head's depth map (its dense surface, not the
        contact map) at each keypoint and at :data:`graspkit.pipeline.ranking.SPREAD_OFFSETS_PX`
        around it; None without a dense head with a depth field."""
        from graspkit.pipeline.ranking import SPREAD_OFFSETS_PX

        if dense_out is None or not getattr(self.head, "depth_fields", ()):
            return None
        name = self.head.depth_fields[0]
        offsets = keypoints.new_tensor(SPREAD_OFFSETS_PX)  # (S, 2)
        px = (keypoints[:, None, :] + offsets[None]).reshape(-1, 2)  # every keypoint's S pixels, one pass
        idx = batch_index.repeat_interleave(len(offsets))
        at_px = plane_depth_at_keypoints(batch, px, idx, height=self.table_height)
        depth = self.head.at_pixels({name: dense_out[name]}, px, idx, at_px, fields=(name,))[name]
        return depth.reshape(len(keypoints), len(offsets)).double().cpu().numpy()

    def normal_at_keypoints(
        self, normal_out: Mapping[str, Tensor], keypoints: Tensor, batch_index: Tensor
    ) -> Tensor | None:
        """``(K,)`` bool: the normal map defines the closing direction at each keypoint (``None``
        when the normals do not provide it).

        False where the bilinearly sampled normal is shorter than 0.5 (the keypoint lies on or
        next to pixels without a normal, e.g. ground-truth maps off the geometry) or where the
        source's ``"valid"`` map, sampled the same way, is below 0.5.
        """
        if "closing_direction" not in self.provided_by_role:
            return None
        n = sample_at_pixels(normal_out["normals"], keypoints, batch_index)
        ok = torch.linalg.vector_norm(n, dim=-1) >= 0.5
        if "valid" in normal_out:
            valid = normal_out["valid"]
            valid = (valid if valid.ndim == 4 else valid[:, None]).to(n.dtype)
            ok &= sample_at_pixels(valid, keypoints, batch_index)[:, 0] >= 0.5
        return ok

    def predicted_surfaces(self, batch: Batch, dense_out: Mapping[str, Tensor] | None) -> list[np.ndarray]:
        """Per image ``(M_b, 3)`` base-frame points of the dense head's predicted depth, sampled
        every ``surface_stride`` px and kept ``min_height`` m above the table plane
        (:func:`graspkit.pipeline.selection.surface_points`)."""
        if dense_out is None:
            raise ConfigError("collision_check=depth: the head gave no dense maps")
        image = batch["image"]
        B, _, H, W = image.shape
        s = self.surface_stride
        vs, us = torch.meshgrid(torch.arange(0, H, s, device=image.device), torch.arange(0, W, s, device=image.device),
                                indexing="ij")  # fmt: skip
        px = torch.stack([us.reshape(-1), vs.reshape(-1)], dim=-1).to(image.dtype)
        n = px.shape[0]
        idx = torch.arange(B, device=image.device).repeat_interleave(n)
        all_px = px.repeat(B, 1)
        at_px = plane_depth_at_keypoints(batch, all_px, idx, height=self.table_height)
        name = self.head.depth_fields[0]
        depth = self.head.at_pixels({name: dense_out[name]}, all_px, idx, at_px, fields=(name,))[name]
        depth = depth.detach().reshape(B, n)
        out = []
        for b in range(B):
            ctx = context_from_batch(batch, b, self.gripper)
            out.append(surface_points(px.double().cpu().numpy(), depth[b].double().cpu().numpy(), ctx.intrinsics,
                                      ctx.T_base_from_cam, platform_normal=np.asarray(ctx.platform_normal),
                                      height=self.table_height, min_height=self.min_height))  # fmt: skip
        return out

    def footprint_depths(self, batch: Batch, keypoints: Tensor, batch_index: Tensor, depth: Tensor) -> Tensor:
        """``depth`` (the detections' depth field, m, shape ``(K,)`` or ``(K, 1)``) with the footprint
        estimate of :mod:`graspkit.pipeline.footprint` where it exists and lies within
        :attr:`footprint_tolerance` of it (``depth_cue=footprint_oracle``: the objects' mask from the
        batch's ground-truth ``depth``, points more than
        :data:`~graspkit.pipeline.footprint.FOREGROUND_MIN_HEIGHT` above the table);
        ``keypoints (K, 2)`` px, ``batch_index (K,)``. One vectorised pass per image.

        Raises:
            ConfigError: the batch has no ground-truth ``depth``.
        """
        from graspkit.pipeline.footprint import (
            combine_depths,
            down_directions,
            foot_pixels,
            footprint_depth,
            foreground_from_depth,
        )

        if batch.get("depth") is None:
            raise ConfigError(f"depth_cue={self.depth_cue!r}: the batch has no ground-truth 'depth' (gt_depth input)")
        out = depth.clone()
        if len(out) == 0:
            return out
        flat = out.reshape(len(out), -1)[:, 0]
        nearer = self.depth_cue == "footprint_oracle_nearer"
        for b in torch.unique(batch_index).tolist():
            sel = batch_index == b
            ctx = context_from_batch(batch, b, self.gripper)
            K, T, up = np.asarray(ctx.intrinsics.K), np.asarray(ctx.T_base_from_cam), np.asarray(ctx.platform_normal)
            gt = torch.as_tensor(batch["depth"][b]).double().cpu().numpy()
            mask = foreground_from_depth(gt, K, T, up, height=self.table_height)
            uv = keypoints[sel].double().cpu().numpy()
            foot = foot_pixels(uv, down_directions(uv, K, T, up), mask, self.footprint_gap)
            est = footprint_depth(uv, foot, K, T, up, height=self.table_height)
            head = flat[sel].double().cpu().numpy()
            flat[sel] = torch.as_tensor(combine_depths(est, head, self.footprint_tolerance, nearer)).to(flat)
        return out

    def collision_free(
        self,
        grasps: GraspSet,
        ctx: CodecContext,
        surface: np.ndarray | None = None,
        fields: Mapping[str, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, dict[str, int]]:
        """``(N,)`` bool: grasps (base frame) that pass ``collision_check``
        (:mod:`graspkit.pipeline.selection`), and the counts of the others by reason
        (``table_collision`` first, then ``cloud_collision``, ``on_table``, ``surface_collision``
        and ``no_support``); ``surface (M, 3)``: the predicted surface points
        (:meth:`predicted_surfaces`) the ``depth`` check uses; ``fields``: the decoded fields
        ``(N, ...)`` of the grasps, whose keypoint and depth the ``height`` check uses."""
        free = np.ones(len(grasps), dtype=bool)
        hits: dict[str, int] = {}
        if "table" in self.checks:
            bad = table_collision_mask(grasps, self.gripper, platform_normal=np.asarray(ctx.platform_normal),
                                       height=self.table_height, pregrasp_offset=self.pregrasp_offset)  # fmt: skip
            hits["table_collision"] = int(bad.sum())
            free &= ~bad
        if "cloud" in self.checks and len(grasps):
            bad = (other_contact_counts(grasps, self.gripper, sweep=self.pregrasp_offset) > 0) & free
            hits["cloud_collision"] = int(bad.sum())
            free &= ~bad
        if "height" in self.checks and len(grasps):
            if fields is None:
                raise ConfigError("collision_check=height: the grasps' decoded fields were not given")
            low = (self.keypoint_heights(fields, ctx) <= self.min_height) & free
            hits["on_table"] = int(low.sum())
            free &= ~low
        if "depth" in self.checks:
            if surface is None:
                raise ConfigError("collision_check=depth: no predicted surface points were given")
            bad = cloud_collision_mask(grasps, surface, self.gripper, sweep=self.pregrasp_offset) & free
            hits["surface_collision"] = int(bad.sum())
            free &= ~bad
            bare = (closing_region_counts(grasps, surface, self.gripper) < self.min_support) & free
            hits["no_support"] = int(bare.sum())
            free &= ~bare
        return free, hits

    def keypoint_heights(self, fields: Mapping[str, np.ndarray], ctx: CodecContext) -> np.ndarray:
        """``(N,)`` m above the table plane of each detection's surface point: its keypoint ``(u, v)``
        back-projected at its depth (fields of roles ``keypoint`` and ``depth``), in the base frame."""
        roles = fields_for_roles(self.representation, ["keypoint", "depth"])
        uv = np.asarray(fields[roles["keypoint"]], dtype=np.float64).reshape(-1, 2)
        d = np.asarray(fields[roles["depth"]], dtype=np.float64).reshape(-1)
        base = se3.transform_points(np.asarray(ctx.T_base_from_cam, dtype=np.float64), ctx.intrinsics.unproject(uv, d))
        return base @ np.asarray(ctx.platform_normal, dtype=np.float64) - self.table_height

    def offset_fields(self, fields: dict[str, Tensor]) -> Tensor:
        """Add :attr:`oracle_offsets` to ``fields`` (in place, ``{name: (K,)}``); returns ``(K,)``
        bool, the detections whose perturbed values stay in range (depth > 0, width in
        ``[0, max_width]``)."""
        roles = {f.name: f.role for f in self.representation.fields}
        ok = torch.ones_like(fields[next(iter(self.oracle_offsets))], dtype=torch.bool)
        for name, offset in self.oracle_offsets.items():
            v = fields[name] + offset
            fields[name] = v
            ok &= v > 0 if roles[name] == "depth" else (v >= 0) & (v <= self.gripper.max_width)
        return ok

    def decodable(self, fields: Mapping[str, np.ndarray], ctx: CodecContext) -> tuple[np.ndarray, dict[str, int]]:
        """Which predictions the representation can decode, and counts of the others by reason."""
        n = next(iter(fields.values())).shape[0] if fields else 0
        keep = np.ones(n, dtype=bool)
        dropped: dict[str, int] = {}
        if n:
            bad = np.asarray(self.representation.degenerate_mask(fields, ctx), dtype=bool)
            dropped["degenerate"] = int(bad.sum())
            keep &= ~bad
        for name in self.width_fields:
            over = fields[name] > self.gripper.max_width if name in fields else np.zeros(0, dtype=bool)
            if over.any():  # cannot happen with the width activation; refuse rather than clip silently
                raise FieldError(f"head predicted {name!r} widths above the gripper maximum at {format_indices(over)}")
        return keep, dropped


def provided_by_role(rep: Representation, detector: Any, normal_source: Any) -> dict[str, str]:
    """``role -> field name`` of the fields of ``rep`` the detector and the normal source cover.

    A component covers the fields whose :attr:`FieldSpec.role` is among the roles it declares in
    ``provides`` (:mod:`graspkit.core.interfaces`); a normal source covers nothing unless it
    ``produces`` normals.
    """
    roles = list(provided_roles(detector))
    if "normals" in tuple(getattr(normal_source, "produces", ())):
        roles += provided_roles(normal_source)
    return fields_for_roles(rep, roles)


def provided_fields(rep: Representation, normal_source: Any, detector: Any = None) -> set[str]:
    """Names of the fields of ``rep`` the detector and normal source provide (by role: see
    :func:`provided_by_role`; ``detector=None`` means a keypoint detector)."""
    det = detector if detector is not None else _KEYPOINT_DETECTOR
    return set(provided_by_role(rep, det, normal_source).values())


class _KeypointDetectorRoles:
    provides: tuple[str, ...] = ("keypoint",)


_KEYPOINT_DETECTOR = _KeypointDetectorRoles()


def check_coverage(rep: Representation, provided: set[str], head_fields: tuple[str, ...]) -> None:
    """Every field of ``rep`` must come from a component; raise naming the uncovered ones."""
    names = [f.name for f in rep.fields]
    missing = [n for n in names if n not in provided and n not in head_fields]
    if missing:
        raise ConfigError(
            f"representation {rep.name!r} needs fields {names}; {missing} are covered by no component "
            f"(detector/normal source provide {sorted(provided)}, the head regresses {list(head_fields)})"
        )


def context_from_batch(batch: Batch, b: int, gripper: ParallelJawGripper) -> CodecContext:
    """The :class:`CodecContext` of image ``b`` of a batch (intrinsics, camera pose)."""
    K = torch.as_tensor(batch["K"][b]).double().cpu().numpy()
    H, W = batch["image"].shape[-2:]
    T = torch.as_tensor(batch["T_base_from_cam"][b]).double().cpu().numpy()
    normal = batch.get("platform_normal")
    kw = {} if normal is None else {"platform_normal": torch.as_tensor(normal[b]).double().cpu().numpy()}
    return CodecContext(intrinsics=CameraIntrinsics.from_K(K, int(W), int(H)), T_base_from_cam=T, gripper=gripper, **kw)

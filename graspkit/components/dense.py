"""A dense geometry head: one encoder-decoder pass regresses per-pixel field maps, read at keypoints.

Beside the paper's crop head (:class:`~graspkit.components.heads.DWAHead`, one backbone pass per
keypoint crop), :class:`DenseFieldHead` is CenterNet-style: a timm ``features_only`` backbone on
the whole image, the detector's upsampling neck to stride ``s`` (4), and a ``3x3 conv, ReLU, 1x1
conv`` branch per field, giving a map of every regressed field at every cell. The fields of a
detection are the maps sampled bilinearly at its keypoint (cell ``(i, j)`` is centred on pixel
``(j s, i s)``, :mod:`graspkit.data.heatmaps`' convention). Two things a crop cannot give:

* **context**: the receptive field covers the image, so the network sees where an object stands
  on the table, not only a 49-pixel window around the contact;
* **the known table plane** (:mod:`graspkit.components.plane`): its z-depth at every pixel is an
  input channel, and depth is regressed as the ratio to it, ``d = plane_depth(p) * ratio`` with
  ``log ratio = -softplus(x) <= 0`` -- exact where the surface is the table, bounded by it
  everywhere else (every point on or above the plane lies in front of it along the ray). The
  plane depth at a keypoint is computed in closed form at the keypoint's own pixel, not
  interpolated.

Supervision (:meth:`DenseFieldHead.loss`): the depth ratio on *every* pixel with ground-truth
depth (object cells weight 1, table cells ``table_weight``), and every regressed field at the
ground-truth keypoints. Each term is an L1 error in units of a tolerance (``tolerances``:
0.02 in log depth, about 1 cm at 0.5 m; 0.01 m of width; 0.1 rad of angle or of a unit vector's
chord), so a term of 1 means "off by one tolerance on average".

**Fields near the contacts** (``near_radius > 0``): a detector rarely fires exactly on a labelled
contact, and a map supervised only there is undefined a few pixels away (a detection 6 px off a
contact got a 7 mm width). So every object cell (``instance > 0`` where the batch has instance
masks) within ``near_radius`` px of a ground-truth keypoint of its image also takes the non-depth
fields of its *nearest* keypoint as targets: the grasp moved along the surface by a few
millimetres, with the same closing axis, width and angle. Each such field gets a term
``near_<name>``, the cell-mean of the same tolerance-scaled error, weighted ``near_weight`` times
the field's own weight. Depth is not among them: it is supervised on every pixel already.

**Contact depth** (``contact_depth=True``): a contact ``P1`` is usually on the object's
silhouette as the camera sees it (the fingers close across the object), where a stride-``s``
depth map mixes the object's depth with the table's behind it. Even the *true* depth sampled at
the cell centres and read bilinearly at the keypoints is only 65 % within 1 cm of the contact's
depth (MAE 1.4 cm; 3,318 held-out keypoints at ``s = 8``, ``benchmarks/depth_at_contacts.py``).
With this option each depth field gets a second map, ``<name>_contact``, of the same
parameterisation, read at keypoints (``at_pixels``) and supervised only there; the dense map
keeps its per-pixel supervision and is what ``predicted_surfaces`` and the ``depth`` selection
check read. The contact map's cells near a silhouette are free to hold the contact's depth.
A head fine-tuned with ``contact_depth`` from one without it (``train.init.head``) starts its
contact map as a copy of the dense depth branch (:meth:`DenseFieldHead.seed_contact_branches`),
the same function, not a fresh branch.

Output parameterisation by field (the role-based :func:`~graspkit.components.heads.default_activation`):
``"depth"`` as above; ``"width"`` ``sigmoid(x) * max_width``; ``"angle"`` ``sigmoid(x) * pi``;
``"unit"`` ``x / |x|`` over the field's components; ``"identity"`` as is.

**Input channels**: the network reads ``[RGB (3, ImageNet-normalised), the normal source's
channels (in_chans - 3), plane depth (1, with plane_input)]`` in this order
(:meth:`DenseFieldHead.forward`). A head trained without normals initialises one with normal
channels (``train.init.head``, :meth:`DenseFieldHead.inflate_inputs`): same maps, the normal
channels' input weights start at zero.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from graspkit.components.backbones import build_backbone
from graspkit.components.crops import sample_at_pixels
from graspkit.components.detectors import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    _conv_bn_relu,
    neck_forward,
    neck_levels,
    output_branch,
)
from graspkit.components.heads import _check_weights, check_head_fields
from graspkit.components.layers import halve_resolution
from graspkit.components.plane import plane_depth
from graspkit.core.checks import check_shape
from graspkit.core.errors import ConfigError, FieldError
from graspkit.core.representation import FieldSpec
from graspkit.data.heatmaps import instance_at_cells

__all__ = ["CONTACT_SUFFIX", "DEFAULT_TOLERANCES", "DenseFieldHead", "mirror_fold", "plane_depth_at_keypoints"]

CONTACT_PREFIX = "contact."
"""State-dict prefix of the contact maps' branches (``contact_depth``)."""

CONTACT_SUFFIX = "_contact"
"""Output key suffix of a depth field's contact map (``contact_depth=True``): ``"d"`` -> ``"d_contact"``."""

DEFAULT_TOLERANCES: dict[str, float] = {"depth": 0.02, "width": 0.01, "angle": 0.1, "unit": 0.1, "identity": 1.0}
"""Loss tolerance per activation kind (log depth; m; rad; chord; the field's units)."""

PLANE_INPUT_CLIP = 2.0
"""Plane depths (m) are clipped to this before they enter the network (no plane: ``max_depth``)."""

BINS_SUFFIX = "_bins"
"""Output name suffix of an angle field's logits map with ``angle_bins`` (``(B, n, h, w)``)."""

RGB_CHANNELS = 3
"""Image channels at the front of the head's input; the normal source's channels follow them."""

log = logging.getLogger(__name__)


def mirror_fold(angle: Tensor) -> Tensor:
    """``|angle - pi / 2|`` (rad): an angle in ``[0, pi]`` folded onto its distance from ``pi / 2``,
    the same for ``angle`` and its mirror ``pi - angle`` (``mirror_angles``)."""
    return (angle - math.pi / 2).abs()


def plane_depth_at_keypoints(
    batch: Mapping[str, Any], keypoints: Tensor, batch_index: Tensor, *, height: float = 0.0, max_depth: float = 5.0
) -> Tensor:
    """``(K,)`` z-depth (m) of the table plane at each keypoint's own pixel (closed form,
    :func:`graspkit.components.plane.plane_depth`), from the batch's ``K``, ``T_base_from_cam``
    and ``platform_normal`` (default ``+z``) of image ``batch_index``."""
    if keypoints.shape[0] == 0:
        return keypoints.new_zeros((0,))
    b = batch_index.long().to(keypoints.device)
    K = torch.as_tensor(batch["K"]).to(keypoints.device)[b]
    T = torch.as_tensor(batch["T_base_from_cam"]).to(keypoints.device)[b]
    normal = batch.get("platform_normal")
    n = None if normal is None else torch.as_tensor(normal).to(keypoints.device)[b]
    depth, _ = plane_depth(K, T, keypoints[:, None, :], normal=n, height=height, max_depth=max_depth)
    return depth[:, 0]


class DenseFieldHead(nn.Module):
    """Dense field regression: ``maps (B, in_chans, H, W)`` + plane depth -> per-cell field maps.

    Args:
        fields: the fields to regress (names unique).
        max_width: the gripper's maximum opening, m.
        backbone: a registered backbone or timm model name (``features_only``, reductions doubling
            up to 32, e.g. ``"resnet18"``, ``"mobilenetv3_large_100"``); randomly initialised.
        in_chans: image channels (3 RGB + the normal source's channels); the plane depth is one
            more channel the head adds itself.
        stride: output stride of the maps on the network's input (a backbone reduction).
        downsample: ``1`` or ``2``: the network reads the image at ``1 / downsample`` resolution
            (a ``[1, 2, 1]`` tent filter, then every other pixel, so input pixel ``k`` is image
            pixel ``2k`` exactly); the maps then have stride ``stride * downsample`` in image
            pixels. ``2`` is four times cheaper.
        neck_channels, head_channels: widths of the neck and of each field's branch.
        plane_input: feed the plane depth as an input channel (the depth ratio is always relative
            to the plane).
        table_weight: weight of table cells in the dense depth term (object cells: 1).
        tolerances: per activation kind, see :data:`DEFAULT_TOLERANCES`.
        loss_weights: per field (default 1), and ``"dense_depth"`` for the dense term.
        activations: per-field overrides of the activation kind.
        max_plane_depth: depth (m) used where a ray misses the plane.
        contact_depth: give each depth field a second map read at keypoints and supervised only
            there (module docstring, "Contact depth"); the dense map stays for every pixel.
        angle_bins: ``0`` (default): an angle field is regressed (``sigmoid(x) * pi``, L1). ``n > 0``:
            each angle field gets a branch of ``n`` logits over equal bins of ``[0, pi]`` (bin ``k``
            centred at ``(k + 1/2) pi / n``), trained with the cross-entropy of the target's bin at the
            keypoints (in nats, times the field's loss weight); its value is the softmax-weighted mean
            of the centres of the most likely bin and its two neighbours. A classifier predicts the
            mode where the targets at one place are spread (a regressor their median). The
            regression branch stays (``train.init`` from a regressing head loads it; the bins start
            fresh) and is unused; ``near_radius`` adds no term for a binned field.
        mirror_angles: a loss option: every regressed angle field (``[0, pi]``) is compared by its
            distance from ``pi / 2``, ``| |x - pi/2| - |x* - pi/2| |``, so ``x`` and ``pi - x`` cost the
            same. For MonoGraspNet's ``phi`` these are the two mirror grasps about the closing axis
            (:meth:`graspkit_monograsp.MonoGraspRepresentation.camera_side`): a contact's labels
            hold both (an approach tilted to either side of the closing axis), and a regressor fed
            both learns their mean, ``pi / 2``, the top-down approach, wherever the labels are tilted.
            With this option the head learns only the tilt; the pipeline's
            ``approach_side=camera`` chooses the side at inference. Not with ``angle_bins``.
        backbone_kwargs: extra backbone options.
    """

    input_kind: ClassVar[str] = "image"
    loss_options: ClassVar[tuple[str, ...]] = (
        "table_weight", "tolerances", "loss_weights", "near_radius", "near_weight", "max_plane_depth",
        "mirror_angles",
    )  # fmt: skip
    """Factory options that shape only the loss, not the weights (``train.init`` may change them)."""
    branch_options: ClassVar[tuple[str, ...]] = ("contact_depth", "angle_bins")
    """Options that only add a branch (``train.init`` may change them; an angle-bin branch starts
    fresh, a contact map as a copy of its dense depth branch, :meth:`seed_contact_branches`)."""
    branch_prefixes: ClassVar[tuple[str, ...]] = (CONTACT_PREFIX, "angle_bin_branches.")

    def __init__(
        self,
        fields: Sequence[FieldSpec],
        *,
        max_width: float,
        backbone: str = "resnet18",
        in_chans: int = 3,
        stride: int = 4,
        downsample: int = 1,
        neck_channels: int = 64,
        head_channels: int = 64,
        plane_input: bool = True,
        table_weight: float = 0.1,
        tolerances: Mapping[str, float] | None = None,
        loss_weights: Mapping[str, float] | None = None,
        activations: Mapping[str, str] | None = None,
        max_plane_depth: float = 5.0,
        near_radius: float = 0.0,
        near_weight: float = 1.0,
        contact_depth: bool = False,
        angle_bins: int = 0,
        mirror_angles: bool = False,
        backbone_kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__()
        fields, self.activations = check_head_fields(fields, max_width, in_chans, activations)
        names = [f.name for f in fields]
        if not table_weight >= 0:
            raise FieldError(f"table_weight: must be >= 0, got {table_weight!r}")
        tol = {**DEFAULT_TOLERANCES, **dict(tolerances or {})}
        bad = {k: v for k, v in tol.items() if k not in DEFAULT_TOLERANCES or not (math.isfinite(v) and v > 0)}
        if bad:
            raise FieldError(f"tolerances: need positive values for kinds {list(DEFAULT_TOLERANCES)}, got {bad}")
        self.tolerances = {k: float(v) for k, v in tol.items()}
        self.loss_weights = _check_weights(loss_weights, [*names, "dense_depth"], "loss_weights")
        if not all(math.isfinite(v) and v >= 0 for v in (near_radius, near_weight)):
            raise FieldError(f"near_radius (px), near_weight: must be finite, >= 0; got {near_radius}, {near_weight}")
        self.near_radius = float(near_radius)
        self.near_weight = float(near_weight)
        self.fields = fields
        self.max_width = float(max_width)
        self.in_chans = in_chans
        if downsample not in (1, 2) or isinstance(downsample, bool):
            raise FieldError(f"downsample: must be 1 or 2, got {downsample!r}")
        self.downsample = int(downsample)
        self.net_stride = int(stride)
        self.stride = int(stride) * self.downsample  # of the maps, in image pixels
        self.plane_input = bool(plane_input)
        self.table_weight = float(table_weight)
        self.max_plane_depth = float(max_plane_depth)
        self.depth_fields = tuple(f.name for f in fields if self.activations[f.name] == "depth")
        net_in = in_chans + int(self.plane_input)
        self.backbone = build_backbone(backbone, in_chans=net_in, features_only=True, **dict(backbone_kwargs or {}))
        self.levels, channels, _ = neck_levels(self.backbone, self.net_stride, backbone)
        self.lateral = nn.ModuleList(nn.Conv2d(c, neck_channels, 1) for c in channels)
        self.fuse = nn.ModuleList(_conv_bn_relu(neck_channels, neck_channels) for _ in channels)
        self.branches = nn.ModuleDict(
            {f.name: output_branch(neck_channels, head_channels, math.prod(f.shape)) for f in fields}
        )
        if not isinstance(contact_depth, bool):
            raise FieldError(f"contact_depth: expected a bool, got {contact_depth!r}")
        self.contact_depth = contact_depth
        clash = sorted({n + CONTACT_SUFFIX for n in self.depth_fields} & set(names))
        if contact_depth and clash:
            raise FieldError(f"contact_depth: fields {clash} clash with the contact maps' output names")
        contact_fields = self.depth_fields if contact_depth else ()
        self.contact = nn.ModuleDict({name: output_branch(neck_channels, head_channels, 1) for name in contact_fields})
        if isinstance(angle_bins, bool) or not isinstance(angle_bins, int) or angle_bins < 0 or angle_bins == 1:
            raise FieldError(f"angle_bins: expected 0 (regression) or an int >= 2, got {angle_bins!r}")
        self.angle_bins = int(angle_bins)
        binned = [f.name for f in fields if self.activations[f.name] == "angle"] if angle_bins else []
        self.binned_fields = tuple(binned)
        self.angle_bin_branches = nn.ModuleDict(
            {name: output_branch(neck_channels, head_channels, self.angle_bins) for name in binned}
        )
        if not isinstance(mirror_angles, bool):
            raise FieldError(f"mirror_angles: expected a bool, got {mirror_angles!r}")
        if mirror_angles and binned:
            raise FieldError(f"mirror_angles: not with angle_bins={angle_bins} (fields {binned} are classified)")
        self.mirror_angles = mirror_angles
        depth_branches = [self.branches[n] for n in self.depth_fields] + list(self.contact.values())
        for bias in (b[-1].bias for b in depth_branches):  # start near the table: ratio exp(-softplus(b)) ~ 0.9
            nn.init.constant_(bias, math.log(math.expm1(-math.log(0.9))))
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).reshape(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).reshape(1, 3, 1, 1), persistent=False)

    @property
    def field_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    # ------------------------------------------------------------------ train.init from another head
    def input_conv_keys(self) -> tuple[str, ...]:
        """State-dict keys of the weights of the backbone's convolutions that read the network's
        input (``in_chans`` + the plane channel), e.g. ``("backbone.conv1.weight",)``."""
        net_in = self.in_chans + int(self.plane_input)
        return tuple(
            f"backbone.{name}.weight"
            for name, m in self.backbone.named_modules()
            if isinstance(m, nn.Conv2d) and m.in_channels == net_in and m.groups == 1
        )

    def input_channels(self, in_chans: int) -> list[str]:
        """What each input channel of the network is for a head of ``in_chans`` image channels
        (``"rgb"``, ``"normals"``, ``"plane"``), in :meth:`forward`'s order."""
        extra = in_chans - RGB_CHANNELS
        return ["rgb"] * RGB_CHANNELS + ["normals"] * extra + ["plane"] * int(self.plane_input)

    def inflate_inputs(self, state: Mapping[str, Tensor], saved_in_chans: int = RGB_CHANNELS) -> dict[str, Tensor]:
        """``state`` of a head that read ``saved_in_chans`` = 3 image channels (RGB, trained with
        ``normal_source=none``) made a state of this head, which reads the normal channels too:
        each input convolution's weights of the RGB and plane channels are copied to their columns
        (the normals sit between them, :meth:`input_channels`), the normal channels' columns are
        zero, every other weight is as saved. The head then computes exactly the saved head's maps
        whatever the normals are, and learns to use them from there (their weights get gradients).

        Raises:
            ConfigError: this head has no normal channels, the saved one had (the reverse cannot
                keep the saved head's function: refused), or the shapes are not those of such a head.
        """
        if saved_in_chans != RGB_CHANNELS or self.in_chans <= RGB_CHANNELS:
            raise ConfigError(
                f"inflate_inputs: needs a saved head of {RGB_CHANNELS} image channels (RGB, trained without normals) "
                f"and this head with normal channels; got {saved_in_chans} -> {self.in_chans}"
            )
        old_layout, new_layout = self.input_channels(saved_in_chans), self.input_channels(self.in_chans)
        own = self.state_dict()
        out = dict(state)
        keys = self.input_conv_keys()
        if not keys:
            raise ConfigError(f"inflate_inputs: found no convolution of the backbone that reads the {len(new_layout)} "
                              "input channels")  # fmt: skip
        for key in keys:
            w, want = state.get(key), own[key].shape
            saved_shape = (want[0], len(old_layout), *want[2:])
            if w is None or tuple(w.shape) != saved_shape:
                got = None if w is None else tuple(w.shape)
                raise ConfigError(f"inflate_inputs: {key} should be {saved_shape} in the saved head, got {got}")
            new = w.new_zeros(want)
            src = [i for i, kind in enumerate(old_layout) if kind != "normals"]
            dst = [i for i, kind in enumerate(new_layout) if kind != "normals"]
            new[:, dst] = w[:, src]
            out[key] = new
        return out

    def seed_contact_branches(self, state: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """``state`` with a contact map (``contact_depth``) that the saved head lacks seeded from its
        dense depth branch: ``contact.<name>.*`` = ``branches.<name>.*`` (the same module shape), so
        the contact map starts as exactly the dense map and fine-tuning at the keypoints specialises
        it. A saved contact branch is kept as it is; without ``contact_depth`` nothing changes."""
        out = dict(state)
        for name in self.contact:
            head, src = f"{CONTACT_PREFIX}{name}.", f"branches.{name}."
            if any(k.startswith(head) for k in out):
                continue
            copied = {head + k[len(src) :]: v.clone() for k, v in state.items() if k.startswith(src)}
            if copied:
                out.update(copied)
                log.info("init: contact map %s%s seeded from the dense depth branch %s", CONTACT_PREFIX, name, src)
        return out

    def adapt_state_dict(
        self,
        state: Mapping[str, Tensor],
        saved_slot_config: Mapping[str, Any] | None = None,
        saved_pipeline_config: Mapping[str, Any] | None = None,
    ) -> dict[str, Tensor]:
        """The hook of :func:`graspkit.pipeline.checkpoint.load_component_weights`: a saved head's
        ``state`` made loadable into this one before the strict load.

        A contact map (``contact_depth``) the saved head lacks is seeded from its dense depth
        branch (:meth:`seed_contact_branches`). Beyond that, one case is adapted: the saved head
        read RGB only (``normal_source=none``) and this one reads the normal channels too, with the
        same fields and options (the slot configs were compared already): :meth:`inflate_inputs`,
        logged. A saved head with normal channels into one with fewer is refused, as is a head with
        other fields (other output branches) in that case; every other state is returned as it is,
        for the strict load to judge.

        Raises:
            ConfigError: the refused cases (load_component_weights raises them as
                :class:`~graspkit.pipeline.checkpoint.CheckpointConfigError`).
        """
        state = self.seed_contact_branches(state)
        own = self.state_dict()
        keys = [k for k in self.input_conv_keys() if k in state and state[k].ndim == 4]
        if not keys or all(state[k].shape == own[k].shape for k in keys):
            return dict(state)
        saved_in = int(state[keys[0]].shape[1]) - int(self.plane_input)
        ns = (saved_pipeline_config or {}).get("normal_source")
        name = ns.get("name") if isinstance(ns, Mapping) else None
        trained = f" (trained with normal_source={name})" if name else ""
        if saved_in > self.in_chans:
            raise ConfigError(
                f"the saved head reads {saved_in} image channels{trained}, this one {self.in_chans}: a head trained "
                "with normal channels does not initialise one without them (its function depends on the normals); "
                "initialise from a head trained with the same normal source, or train this one afresh"
            )
        if saved_in != RGB_CHANNELS:
            return dict(state)  # not the no-normals case: the strict load reports the mismatch
        saved_fields = sorted({k.split(".")[1] for k in state if k.startswith("branches.")})
        if saved_fields != sorted(self.field_names):
            raise ConfigError(
                f"the saved head{trained} regresses {saved_fields}, this one {sorted(self.field_names)}: other fields "
                "are other output branches. A no-normals head regresses n_x; to give it normal inputs build the "
                "normal source with closing_direction=false, so this head regresses n_x too"
            )
        out = self.inflate_inputs(state, saved_in)
        log.info(
            "init: dense head inflated from %d to %d image channels%s: %s copied for RGB and plane, the %d normal "
            "channels start at zero weight (the same maps as the saved head)",
            saved_in, self.in_chans, trained, ", ".join(keys), self.in_chans - saved_in,
        )  # fmt: skip
        return out

    def forward(self, maps: Tensor, plane: Tensor) -> dict[str, Tensor]:
        """Field maps at stride ``s``.

        Args:
            maps: ``(B, in_chans, H, W)``: RGB in ``[0, 1]`` (normalised here with the ImageNet
                statistics) and the normal source's channels.
            plane: ``(B, 1, H, W)`` the table plane's z-depth, m (:func:`~graspkit.components.plane.plane_depth_map`).
        Returns:
            ``{name: (B, *shape, h, w)}`` with ``(h, w) = (ceil(H/s), ceil(W/s))``, activated; a
            depth field's map is the log ratio to the plane depth (``<= 0``), not metres. With
            ``contact_depth`` also ``{name + CONTACT_SUFFIX: (B, h, w)}`` per depth field, the same.
        """
        check_shape(maps, (self.in_chans, None, None), "maps", batch_ndim=1)
        B, _, H, W = maps.shape
        check_shape(plane, (1, H, W), "plane", batch_ndim=1)
        rgb = (maps[:, :3] - self.mean.to(maps.dtype)) / self.std.to(maps.dtype)
        parts = [rgb, maps[:, 3:]]
        if self.plane_input:
            parts.append(plane.to(maps.dtype).clamp(max=PLANE_INPUT_CLIP) - 0.5)
        x = torch.cat(parts, dim=1)
        if self.downsample == 2:
            x = halve_resolution(x)
        h_in, w_in = x.shape[-2:]
        x = F.pad(x, (0, -w_in % 32, 0, -h_in % 32))
        feats = self.backbone(x)
        y = neck_forward([feats[i] for i in self.levels], self.lateral, self.fuse)
        h, w = -(-H // self.stride), -(-W // self.stride)
        y = y[..., :h, :w]
        if y.shape[-2:] != (h, w):
            raise FieldError(f"maps: expected ({h}, {w}) cells from a {H}x{W} image, got {tuple(y.shape[-2:])}")
        out: dict[str, Tensor] = {}
        for f in self.fields:
            z = self.branches[f.name](y).reshape(B, *f.shape, h, w)
            out[f.name] = self._activate(self.activations[f.name], z, len(f.shape))
        for name, branch in self.contact.items():
            out[name + CONTACT_SUFFIX] = self._activate("depth", branch(y).reshape(B, h, w), 0)
        for name, branch in self.angle_bin_branches.items():
            logits = branch(y)
            out[name + BINS_SUFFIX] = logits
            out[name] = self.angle_from_logits(logits, dim=1)
        return out

    def angle_from_logits(self, logits: Tensor, dim: int = -1) -> Tensor:
        """Angles (rad) from ``angle_bins`` logits along ``dim``: the softmax-weighted mean of the
        centres of the most likely bin and its two neighbours (those inside ``[0, pi]``)."""
        n = self.angle_bins
        centres = (torch.arange(n, device=logits.device, dtype=logits.dtype) + 0.5) * (math.pi / n)
        x = logits.movedim(dim, -1)
        prob = torch.softmax(x, dim=-1)
        k = prob.argmax(dim=-1, keepdim=True)
        near = (torch.arange(n, device=logits.device) - k).abs() <= 1
        w = prob * near
        return (w * centres).sum(-1) / w.sum(-1).clamp(min=1e-12)

    def angle_bin_index(self, angle: Tensor) -> Tensor:
        """The bin (int64) of angles in rad, ``floor(angle / pi * n)`` clipped to ``[0, n - 1]``."""
        return (angle / math.pi * self.angle_bins).floor().clamp(0, self.angle_bins - 1).to(torch.int64)

    def _activate(self, kind: str, x: Tensor, n_dims: int) -> Tensor:
        if kind == "depth":
            return -F.softplus(x)
        if kind == "width":
            return torch.sigmoid(x) * self.max_width
        if kind == "angle":
            return torch.sigmoid(x) * math.pi
        if kind == "unit":
            return F.normalize(x, dim=1, eps=1e-12)
        return x

    def at_pixels(
        self,
        out: Mapping[str, Tensor],
        keypoints: Tensor,
        batch_index: Tensor,
        plane_at_keypoints: Tensor,
        fields: Sequence[str] | None = None,
    ) -> dict[str, Tensor]:
        """The fields at ``keypoints (K, 2)`` px of images ``batch_index (K,)``: ``{name: (K, *shape)}``
        in the fields' units (depth ``= plane_at_keypoints * exp(log ratio)``, m); differentiable.
        ``fields``: the names to read (default every regressed field; ``out`` needs only those).
        A depth field is read from its contact map when ``out`` has one (``contact_depth``), else
        from its dense map (so ``{name: out[name]}`` reads the dense surface)."""
        check_shape(keypoints, (2,), "keypoints", batch_ndim=1)
        wanted = [f for f in self.fields if fields is None or f.name in fields]
        unknown = sorted(set(fields or ()) - {f.name for f in self.fields})
        if unknown:
            raise FieldError(f"at_pixels: {unknown} are not fields of this head ({list(self.field_names)})")
        cells = keypoints.to(next(iter(out.values())).dtype) / self.stride
        if keypoints.shape[0] == 0:
            return {f.name: cells.new_zeros((0, *f.shape)) for f in wanted}
        result: dict[str, Tensor] = {}
        for f in wanted:
            m = out.get(f.name + CONTACT_SUFFIX, out[f.name]) if self.activations[f.name] == "depth" else out[f.name]
            flat = m.reshape(m.shape[0], -1, *m.shape[-2:])
            v = sample_at_pixels(flat, cells, batch_index).reshape(-1, *f.shape)
            kind = self.activations[f.name]
            if f.name in self.binned_fields:  # the logits, read bilinearly, decoded at the keypoint
                logits = out[f.name + BINS_SUFFIX]
                v = self.angle_from_logits(sample_at_pixels(logits, cells, batch_index), dim=-1).reshape(-1, *f.shape)
            if kind == "depth":
                v = plane_at_keypoints.to(v.dtype) * torch.exp(v)
            elif kind == "unit":
                v = F.normalize(v, dim=-1, eps=1e-12)
            result[f.name] = v
        return result

    def loss_terms(
        self,
        out: Mapping[str, Tensor],
        batch: Mapping[str, Any],
        plane: Tensor,
        keypoints: Tensor,
        batch_index: Tensor,
        targets: Mapping[str, Tensor],
        plane_at_keypoints: Tensor,
    ) -> dict[str, Tensor]:
        """Per-term losses (see the module docstring): ``"dense_depth"`` (when the head regresses
        depth and the batch has ``"depth"``) and one per field at the keypoints."""
        terms: dict[str, Tensor] = {}
        ref = next(iter(out.values()))
        if self.depth_fields and "depth" in batch:
            s = self.stride
            gt = batch["depth"][:, :, ::s, ::s].to(ref.dtype)
            pl = plane[:, :, ::s, ::s].to(ref.dtype)
            pred = out[self.depth_fields[0]][:, None]  # (B, 1, h, w) like the targets
            ok = (gt > 0) & (pl < self.max_plane_depth)
            weight = ok.to(ref.dtype)
            if "instance" in batch:
                inst = instance_at_cells(torch.as_tensor(batch["instance"]).to(ref.device), s)[:, None]
                weight = weight * torch.where(inst > 0, 1.0, self.table_weight).to(ref.dtype)
            target = torch.log(torch.where(ok, gt, pl).clamp(min=1e-6) / pl.clamp(min=1e-6)).clamp(max=0.0)
            err = (pred - target).abs() / self.tolerances["depth"]
            terms["dense_depth"] = (err * weight).sum() / weight.sum().clamp(min=1.0)
        pred_k = self.at_pixels(out, keypoints, batch_index, plane_at_keypoints)
        cells = keypoints.to(ref.dtype) / self.stride
        for f in self.fields:
            kind = self.activations[f.name]
            p, t = pred_k[f.name], targets[f.name].to(ref.dtype)
            if f.name in self.binned_fields:  # cross-entropy of the target's bin, nats (no tolerance)
                logits = sample_at_pixels(out[f.name + BINS_SUFFIX], cells, batch_index) if len(t) else None
                terms[f.name] = (F.cross_entropy(logits, self.angle_bin_index(t.reshape(-1))) if logits is not None
                                 else ref.sum() * 0.0)  # fmt: skip
                continue
            if kind == "depth":
                e = (torch.log(p.clamp(min=1e-6)) - torch.log(t.clamp(min=1e-6))).abs()
            elif kind == "unit":
                e = torch.linalg.vector_norm(p - t, dim=-1)
            else:
                if kind == "angle" and self.mirror_angles:
                    p, t = mirror_fold(p), mirror_fold(t)
                e = (p - t).abs().reshape(p.shape[0], max(1, math.prod(f.shape))).mean(dim=-1)
            e = e / self.tolerances[kind]
            terms[f.name] = e.mean() if e.numel() else ref.sum() * 0.0
        if self.near_radius > 0:
            terms.update(self.near_terms(out, batch, keypoints, batch_index, targets))
        return terms

    def near_terms(
        self,
        out: Mapping[str, Tensor],
        batch: Mapping[str, Any],
        keypoints: Tensor,
        batch_index: Tensor,
        targets: Mapping[str, Tensor],
    ) -> dict[str, Tensor]:
        """``{"near_<name>": ()}`` for every non-depth field: the tolerance-scaled error of the map at
        every object cell within ``near_radius`` px of a ground-truth keypoint of its image, against
        that nearest keypoint's fields (module docstring); ``0`` when no cell qualifies."""
        ref = next(iter(out.values()))
        B, (h, w), s = ref.shape[0], ref.shape[-2:], self.stride
        names = [f for f in self.fields if self.activations[f.name] != "depth" and f.name not in self.binned_fields]
        if not names:
            return {}
        vs, us = torch.meshgrid(torch.arange(h, device=ref.device, dtype=ref.dtype) * s,
                                torch.arange(w, device=ref.device, dtype=ref.dtype) * s, indexing="ij")  # fmt: skip
        cells = torch.stack([us.reshape(-1), vs.reshape(-1)], dim=-1)  # (hw, 2) px
        kp = keypoints.to(ref.dtype)
        dist = torch.cdist(cells[None].expand(B, -1, -1), kp[None].expand(B, -1, -1)) if len(kp) else None
        if dist is None:
            return {f"near_{f.name}": ref.sum() * 0.0 for f in names}
        other = batch_index.to(ref.device)[None, :] != torch.arange(B, device=ref.device)[:, None]  # (B, K)
        dist = dist.masked_fill(other[:, None, :], float("inf"))
        nearest_d, nearest = dist.min(dim=-1)  # (B, hw)
        use = nearest_d <= self.near_radius
        if "instance" in batch:
            inst = instance_at_cells(torch.as_tensor(batch["instance"]).to(ref.device), s).reshape(B, -1)
            use &= inst > 0
        terms: dict[str, Tensor] = {}
        n_use = use.sum()
        for f in names:
            kind = self.activations[f.name]
            m = out[f.name].reshape(B, -1, h * w).transpose(1, 2)[use]  # (n, C)
            t = targets[f.name].to(ref.dtype).reshape(len(kp), -1)[nearest[use]]
            if kind == "angle" and self.mirror_angles:
                m, t = mirror_fold(m), mirror_fold(t)
            e = torch.linalg.vector_norm(m - t, dim=-1) if kind == "unit" else (m - t).abs().mean(dim=-1)
            e = e / self.tolerances[kind]
            terms[f"near_{f.name}"] = e.sum() / n_use.clamp(min=1) if e.numel() else ref.sum() * 0.0
        return terms

    def loss(
        self,
        out: Mapping[str, Tensor],
        batch: Mapping[str, Any],
        plane: Tensor,
        keypoints: Tensor,
        batch_index: Tensor,
        targets: Mapping[str, Tensor],
        plane_at_keypoints: Tensor,
    ) -> Tensor:
        """The weighted sum of :meth:`loss_terms` (same arguments)."""
        return self.loss_from_terms(
            self.loss_terms(out, batch, plane, keypoints, batch_index, targets, plane_at_keypoints)
        )

    def loss_from_terms(self, terms: Mapping[str, Tensor]) -> Tensor:
        """``sum_t loss_weights[t] * terms[t]`` (a ``near_<name>`` term: ``near_weight *
        loss_weights[name]``)."""
        total: Tensor | None = None
        for name, term in terms.items():
            if name.startswith("near_") and name not in self.loss_weights:
                part = self.near_weight * self.loss_weights[name[len("near_") :]] * term
            else:
                part = self.loss_weights[name] * term
            total = part if total is None else total + part
        if total is None:
            raise FieldError("loss: no terms")
        return total

"""The DWA head: per-keypoint regression of a representation's remaining fields from keypoint crops.

MonoGraspNet's DWA-Network: a Swin-B backbone on ``112 x 112 x 6`` crops (RGB ‖ normals, patch
size 2, stage-4 features ``7 x 7 x 1024``), then one fully connected branch per regressed field
(``d``, ``w``, ``phi``), each trained with an L2 loss.

Here the branches are built from the representation's :class:`~graspkit.core.FieldSpec` objects:
the head regresses the representation's fields minus those other components provide (the
detector covers the ``"keypoint"`` role, MonoGraspNet's ``p``; the normal source the
``"closing_direction"`` role, ``n_x``); the pipeline supplies them at build time::

    head = DWAHead.from_representation(rep, provided={"p", "n_x"}, max_width=gripper.max_width,
                                       backbone="swin_base_paper", in_chans=3 + source.out_channels)

Output parameterisation by field (``activation`` names; override per field with
``activations={"name": kind}``):
    * ``"width"`` — scalar ``"m"`` field with role ``"width"``: ``sigmoid(x) * max_width`` in
      ``(0, max_width)`` m;
    * ``"depth"`` — scalar ``"m"`` field with role ``"depth"``: ``softplus(x) + min_depth`` metres (> 0);
    * ``"angle"`` — role ``"angle"`` or ``"rad"`` fields (angles in ``[0, pi]``, e.g. MonoGraspNet's
      dihedral ``phi``):
      ``sigmoid(x) * pi``;
    * ``"unit"`` — ``"1"`` fields of shape ``(3,)`` (unit vectors): ``x / |x|``;
    * ``"identity"`` — everything else (pixels, points in metres, dimensionless scalars).

The branches act on the backbone's globally average-pooled features (timm ``num_classes=0``:
``1024`` for Swin-B); the paper does not say how its ``7 x 7 x 1024`` map is reduced.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from graspkit.components.backbones import build_backbone
from graspkit.core.checks import check_shape
from graspkit.core.errors import FieldError, ShapeError, WidthError
from graspkit.core.representation import FieldSpec, Representation

Activation = Literal["width", "depth", "angle", "unit", "identity"]
ACTIVATIONS: tuple[str, ...] = ("width", "depth", "angle", "unit", "identity")


def default_activation(spec: FieldSpec) -> Activation:
    """The output parameterisation of a field (see the module docstring)."""
    if spec.role == "width" and spec.units == "m" and spec.shape == ():
        return "width"
    if spec.role == "depth" and spec.units == "m" and spec.shape == ():
        return "depth"
    if spec.role == "angle" or spec.units == "rad":
        return "angle"
    if spec.units == "1" and spec.shape == (3,):
        return "unit"
    return "identity"


def check_head_fields(
    fields: Sequence[FieldSpec], max_width: float, in_chans: int, activations: Mapping[str, str] | None
) -> tuple[tuple[FieldSpec, ...], dict[str, str]]:
    """The checks every head's constructor shares: non-empty, uniquely named ``fields``; a finite
    ``max_width > 0`` m; an integer ``in_chans >= 1``; ``activations`` overrides naming head fields
    and valid kinds. Returns the fields as a tuple and ``{name: activation kind}``.

    Raises:
        FieldError / WidthError: naming the argument that is wrong.
    """
    fields = tuple(fields)
    if not fields or not all(isinstance(f, FieldSpec) for f in fields):
        raise FieldError(f"fields: need a non-empty sequence of FieldSpec, got {fields!r}")
    names = [f.name for f in fields]
    if len(set(names)) != len(names):
        raise FieldError(f"fields: duplicate names in {names}")
    try:
        width_ok = not isinstance(max_width, bool) and math.isfinite(float(max_width)) and float(max_width) > 0
    except (TypeError, ValueError):
        width_ok = False
    if not width_ok:
        raise WidthError(f"max_width: must be a finite number > 0 m, got {max_width!r}")
    if isinstance(in_chans, bool) or not isinstance(in_chans, int) or in_chans < 1:
        raise FieldError(f"in_chans: must be an integer >= 1, got {in_chans!r}")
    overrides = dict(activations or {})
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise FieldError(f"activations: unknown fields {unknown}; head fields are {names}")
    kinds: dict[str, str] = {}
    for f in fields:
        kind = overrides.get(f.name, default_activation(f))
        if kind not in ACTIVATIONS:
            raise FieldError(f"activations[{f.name!r}]: expected one of {list(ACTIVATIONS)}, got {kind!r}")
        if kind == "unit" and (len(f.shape) != 1 or f.shape[0] < 2):
            raise FieldError(f"activations[{f.name!r}]: 'unit' needs a vector field, shape is {f.shape}")
        kinds[f.name] = kind
    return fields, kinds


class DWAHead(nn.Module):
    """Per-keypoint field regression: crops ``(K, in_chans, S, S)`` -> ``{name: (K, *shape)}``.

    Args:
        fields: the fields to regress (the representation's minus the provided ones); names unique.
        max_width: the gripper's maximum opening in metres (scale of ``"width"`` fields).
        backbone: a preset of :mod:`graspkit.builtin.backbones` (``"resnet18"``, ...,
            ``"swin_base_paper"``, which needs 112 x 112 crops) or any timm model name; randomly
            initialised.
        in_chans: crop channels (6 = RGB ‖ normals, 3 without normals).
        hidden_dim: width of each branch's hidden layer (``Linear -> ReLU -> Linear``).
        min_depth: offset of the ``"depth"`` activation, metres.
        activations: per-field overrides of :func:`default_activation`.
        loss_weights: per-field weights used by :meth:`loss` (default 1 each).
        backbone_kwargs: extra keyword arguments for ``timm.create_model``.
    """

    def __init__(
        self,
        fields: Sequence[FieldSpec],
        *,
        max_width: float,
        backbone: str = "resnet18",
        in_chans: int = 6,
        hidden_dim: int = 256,
        min_depth: float = 1e-3,
        activations: Mapping[str, str] | None = None,
        loss_weights: Mapping[str, float] | None = None,
        backbone_kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__()
        fields, self.activations = check_head_fields(fields, max_width, in_chans, activations)
        names = [f.name for f in fields]
        if not min_depth >= 0:
            raise FieldError(f"min_depth: must be >= 0 m, got {min_depth!r}")
        self.loss_weights = _check_weights(loss_weights, names, "loss_weights")
        self.fields = fields
        self.max_width = float(max_width)
        self.min_depth = float(min_depth)
        self.in_chans = in_chans
        self.backbone = build_backbone(backbone, in_chans=in_chans, **dict(backbone_kwargs or {}))
        # pooled feature width: timm models with a pre-logits head (e.g. MobileNetV3) report it as
        # head_hidden_size, which differs from num_features (the last feature map)
        features = int(getattr(self.backbone, "head_hidden_size", None) or self.backbone.num_features)
        self.branches = nn.ModuleDict(
            {
                f.name: nn.Sequential(
                    nn.Linear(features, hidden_dim), nn.ReLU(inplace=True), nn.Linear(hidden_dim, math.prod(f.shape))
                )
                for f in fields
            }
        )

    @classmethod
    def from_representation(
        cls, rep: Representation, *, provided: Collection[str] = ("p", "n_x"), **kwargs: Any
    ) -> DWAHead:
        """A head for ``rep``'s fields minus ``provided`` (what the detector / normal source give).

        ``provided`` names what the other components offer; names that are not fields of ``rep``
        are simply not needed (e.g. ``"p"`` for Contact-GraspNet's ``(P1, n_x, n_z, w)``, which
        leaves ``(P1, n_z, w)``). ``kwargs`` go to the constructor (``max_width`` is required).

        Raises:
            FieldError: when ``provided`` covers every field (nothing left to regress).
        """
        provided = set(provided)
        fields = [f for f in rep.fields if f.name not in provided]
        if not fields:
            raise FieldError(f"provided: {sorted(provided)} covers every field of {rep.name!r}; the head has no work")
        return cls(fields, **kwargs)

    @property
    def field_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def forward(self, crops: Tensor) -> dict[str, Tensor]:
        """Crops ``(K, in_chans, S, S)`` -> ``{name: (K, *field.shape)}`` in the fields' units."""
        check_shape(crops, (self.in_chans, None, None), "crops", batch_ndim=1)
        feats = self.backbone(crops)
        out: dict[str, Tensor] = {}
        for f in self.fields:
            x = self.branches[f.name](feats).reshape(crops.shape[0], *f.shape)
            out[f.name] = self._activate(self.activations[f.name], x)
        return out

    def _activate(self, kind: str, x: Tensor) -> Tensor:
        if kind == "width":
            return torch.sigmoid(x) * self.max_width
        if kind == "depth":
            return F.softplus(x) + self.min_depth
        if kind == "angle":
            return torch.sigmoid(x) * math.pi
        if kind == "unit":
            return F.normalize(x, dim=-1, eps=1e-12)
        return x

    def loss(self, pred: Mapping[str, Tensor], target: Mapping[str, Tensor]) -> Tensor:
        """:func:`dwa_l2_loss` with this head's ``loss_weights``."""
        return dwa_l2_loss(pred, target, self.loss_weights)


def _check_weights(weights: Mapping[str, float] | None, names: Sequence[str], label: str) -> dict[str, float]:
    weights = dict(weights or {})
    unknown = sorted(set(weights) - set(names))
    if unknown:
        raise FieldError(f"{label}: unknown fields {unknown}; fields are {list(names)}")
    for name, w in weights.items():
        if not (math.isfinite(float(w)) and float(w) >= 0):
            raise FieldError(f"{label}[{name!r}]: must be finite and >= 0, got {w!r}")
    return {n: float(weights.get(n, 1.0)) for n in names}


def dwa_l2_terms(pred: Mapping[str, Tensor], target: Mapping[str, Tensor]) -> dict[str, Tensor]:
    """Per-field mean squared errors ``mean((pred[f] - target[f])^2)`` over keypoints and components.

    Every field of ``pred`` needs a target of the same shape; extra target keys (e.g. the
    detector's ``"p"``) are ignored. Angles are compared directly (``phi`` lives in ``[0, pi]``,
    no wrap-around); unit vectors by their Euclidean difference (``|a - b|^2 = 2 - 2 cos``).
    With no keypoints (``K = 0``) every term is 0, attached to the graph (never NaN).
    """
    terms: dict[str, Tensor] = {}
    for name, p in pred.items():
        if name not in target:
            raise FieldError(f"target: has no {name!r} (keys: {sorted(target)})")
        t = target[name]
        if not isinstance(t, Tensor):
            raise FieldError(f"target[{name!r}]: must be a torch.Tensor, got {type(t).__name__}")
        if tuple(t.shape) != tuple(p.shape):
            raise ShapeError(f"target[{name!r}]: expected shape {tuple(p.shape)}, got {tuple(t.shape)}")
        diff = p - t.to(dtype=p.dtype, device=p.device)
        terms[name] = (diff * diff).mean() if diff.numel() else diff.sum()
    return terms


def dwa_l2_loss(
    pred: Mapping[str, Tensor], target: Mapping[str, Tensor], weights: Mapping[str, float] | None = None
) -> Tensor:
    """The DWA loss: ``sum_f weights[f] * mean((pred[f] - target[f])^2)`` (L2 on each field).

    Weights default to 1 (the paper's plain sum). The fields have different units (metres for
    ``d`` and ``w``, radians for ``phi``), so a weight is how many squared metres one squared
    radian is worth; ``w`` (<= 0.08 m) has by far the smallest scale. See :func:`dwa_l2_terms`.

    Args:
        pred: ``{name: (K, *shape)}`` head output.
        target: ``{name: (K, *shape)}`` targets (a superset of ``pred``'s keys is fine).
        weights: per-field weights ``>= 0`` for fields of ``pred`` (missing ones: 1).
    Returns:
        scalar tensor.
    """
    if not pred:
        raise FieldError("pred: no fields to compare")
    terms = dwa_l2_terms(pred, target)
    w = _check_weights(weights, list(pred), "weights")
    total: Tensor | None = None
    for name, term in terms.items():
        total = w[name] * term if total is None else total + w[name] * term
    assert total is not None
    return total


__all__ = ["ACTIVATIONS", "DWAHead", "check_head_fields", "default_activation", "dwa_l2_loss", "dwa_l2_terms"]

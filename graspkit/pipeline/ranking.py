"""Learned grasp ranking: a small classifier of a pipeline's own grasps, trained on their simulated outcomes.

The single-object protocol executes a method's best-scored grasps (``grasps_per_position`` = 5 of
up to ``top_k`` = 50 per image). Ranked by the detector's heatmap score, the bundled no-normals
pipeline's top five succeed on 30 % of the trials while 20 % of all 50 succeed, and the best five of
the 50 would succeed on 72 % (README, "Learned ranking"): the ranking, not only the fields, loses success.
As Contact-GraspNet scores each grasp and GQ-CNN learns a grasp's robustness from simulated
outcomes, :class:`GraspRanker` learns ``P(success)`` of each decoded grasp from
:data:`RANK_FEATURES` — quantities the pipeline has at inference (its detection score, the
regressed fields, the known camera pose and table plane, the dense head's depth maps) — and the
pipeline ranks by it instead of the heatmap score (:attr:`GraspPipeline.ranker
<graspkit.pipeline.pipeline.GraspPipeline.ranker>`).

Training data: ``graspkit evaluate ... rank_data=true`` executes every grasp of every image
(``single.grasps_per_position=50``) on object instances of the familiar split drawn with another
library seed than the evaluation's (``seed=1``: other shapes than the evaluation's seed-0 objects,
seen styles only), and writes the features of each executed grasp with its outcome
(``rank_data.npz``, :func:`save_rank_data`); ``python -m graspkit.pipeline.ranking fit`` trains a
ranker on such files and writes it to a model directory's ``ranker/`` folder, which
:func:`graspkit.pipeline.checkpoint.load_pipeline` attaches. With the clutter protocol,
``rank_data=true`` also writes ``rank_data_clutter.npz``: every attempt executes all the method's
grasps from its scene (the neighbours are there), and the rounds go on unchanged; a ranker trained
on single-object data alone ranks clutter grasps worse than the heatmap score does (README,
"Learned ranking").

A ranker reads a named subset of :data:`RANKER_INPUTS` (``fit --drop`` leaves features out, for
ablations), so rankers of earlier feature lists keep working: :data:`RANK_FEATURES` and their
image-relative twins (:func:`image_relative_features`: each feature minus its median over the
image's grasps, and its rank among them), computed from one image's rows at inference and per
``group`` from rank data, so the stored rank data serve either. Two kinds read them:
:class:`TreeRanker` (gradient-boosted trees, fitted with scikit-learn's
``HistGradientBoostingClassifier``, evaluated in numpy; the shipped kind, ``fit --model trees``) and
:class:`GraspRanker` (an MLP, ``fit --model mlp``, the kind of the rankers before them). Both
give ``score_image(features) -> P(success)``, which the pipeline calls.

Frames and units: base frame (z up along the platform normal), camera frame (OpenCV), metres,
radians; the viewing ray ``r`` of a keypoint ``p`` is ``K^-1 [u, v, 1]^T`` normalised, in the base frame.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from graspkit.core import CodecContext, GraspSet, ParallelJawGripper
from graspkit.core.errors import ConfigError, GraspkitError
from graspkit.io import atomic_write_bytes
from graspkit.pipeline.checkpoint import sha256_hex

__all__ = [
    "RANKER_DIR",
    "RANKER_INPUTS",
    "RANK_FEATURES",
    "RELATIVE_KINDS",
    "GraspRanker",
    "RankerError",
    "TreeRanker",
    "feature_columns",
    "fit_ranker",
    "fit_tree_ranker",
    "image_relative_features",
    "load_rank_data",
    "load_ranker",
    "rank_features",
    "ranker_inputs",
    "save_rank_data",
    "save_ranker",
    "tree_settings",
]

RANKER_DIR = "ranker"
"""Folder of a model directory that holds its ranker (``ranker.json`` + ``ranker.safetensors``)."""

RANK_FEATURES: tuple[str, ...] = (
    "score",  # the detector's heatmap score
    "rank_fraction",  # index among the image's detections, best first, / their number
    "density",  # fraction of the image's other detections within 8 px
    "d",  # m, z-depth of P1
    "w",  # m, width
    "tilt",  # rad, |phi - pi/2|
    "n_x_cam_x",
    "n_x_cam_y",
    "n_x_cam_z",  # closing axis, camera frame
    "plane_depth",  # m, z-depth of the table plane at p
    "depth_ratio",  # d / plane_depth
    "p1_height",  # m, P1 above the table
    "centre_height",  # m, the contact baseline's centre above the table
    "ray_x",
    "ray_y",
    "ray_z",  # |r . n_x|, |r . n_y|, |r . n_z|: where a depth error moves the hand
    "approach_up",  # n_z . up (-1: straight down)
    "hand_clearance",  # m, the fully open hand's lowest point above the table
    "dense_minus_contact",  # m, the dense depth map at p minus d (0 without a dense head)
    "dense_spread",  # m, std of the dense depth at p and 8 px around it (0 without a dense head)
    "surface_swept",  # log(1 + predicted surface points inside the open hand swept from the pre-grasp pose)
    "surface_at_grasp",  # log(1 + predicted surface points inside the open hand at the grasp pose)
    "closing_support",  # log(1 + predicted surface points between the open fingers)
    "contacts_swept",  # log(1 + the image's other predicted contacts inside the swept open hand)
)
"""Per-grasp features, in this order (:func:`rank_features`)."""

RELATIVE_KINDS: tuple[str, ...] = ("rel", "rank")
"""The image-relative twins of each feature (:func:`image_relative_features`): ``<name>_rel`` = the
feature minus its median over the image's grasps, ``<name>_rank`` = its average rank among them
(ties share the mean of their ranks) divided by ``n - 1``, in ``[0, 1]`` (``0.5`` for ``n = 1``)."""

RANKER_INPUTS: tuple[str, ...] = RANK_FEATURES + tuple(f"{n}_{k}" for k in RELATIVE_KINDS for n in RANK_FEATURES)
"""Everything a ranker may read: :data:`RANK_FEATURES`, then their ``_rel`` twins, then their ``_rank``
twins (:func:`ranker_inputs`)."""

DENSITY_RADIUS_PX = 8.0
SPREAD_OFFSETS_PX = ((0.0, 0.0), (8.0, 0.0), (-8.0, 0.0), (0.0, 8.0), (0.0, -8.0))
"""Pixel offsets at which ``dense_spread`` reads the dense depth map."""

FORMAT = "graspkit-ranker"
VERSION = 1


class RankerError(GraspkitError, ValueError):
    """A ranker file or rank-data file that cannot be used (missing, corrupt, other features)."""


def rank_features(
    grasps: GraspSet,
    fields: Mapping[str, np.ndarray],
    scores: np.ndarray,
    ctx: CodecContext,
    gripper: ParallelJawGripper,
    *,
    table_height: float = 0.0,
    dense_depth: np.ndarray | None = None,
    surface: np.ndarray | None = None,
    pregrasp_offset: float = 0.05,
) -> np.ndarray:
    """The :data:`RANK_FEATURES` of ``N`` decoded MonoGraspNet grasps of one image: ``(N, F)`` float64.

    The last four compare the open hand with the predicted geometry, as the ``depth`` and ``cloud``
    checks of :mod:`graspkit.pipeline.selection` do, but as counts the ranker weighs instead of
    hard rejections (the predicted surface lies centimetres off): points inside the palm's and the
    fingers' boxes at full opening swept ``pregrasp_offset`` m back along the approach
    (:func:`~graspkit.pipeline.selection.cloud_collision_counts`), at the grasp pose only, in the
    closing region (:func:`~graspkit.pipeline.selection.closing_region_counts`), and the other
    grasps' contacts ``P1``, ``P2`` in the swept hand (in clutter: the neighbours); each as
    ``log(1 + count)``; the surface ones 0 without ``surface``.

    Args:
        grasps: the decoded grasps, base frame, in detection order (best score first).
        fields: their fields ``n_x (N, 3)`` camera frame, ``p (N, 2)`` px, ``d (N,)`` m, ``w (N,)`` m,
            ``phi (N,)`` rad.
        scores: ``(N,)`` detection scores.
        ctx: the image's codec context (intrinsics, ``T_base_from_cam``, platform normal).
        gripper: the hand (its boxes give ``hand_clearance``).
        table_height: the table plane's height along the platform normal, m.
        dense_depth: ``(N, len(SPREAD_OFFSETS_PX))`` m, the dense head's depth map at each keypoint
            plus the offsets of :data:`SPREAD_OFFSETS_PX` (the first column at the keypoint), or None.
        surface: ``(M, 3)`` base-frame points of the predicted object surface (the dense head's
            depth map above the table, :func:`graspkit.pipeline.selection.surface_points`), or None.
        pregrasp_offset: m, how far behind the grasp pose the approach starts (the trial's).

    Raises:
        ConfigError: fields missing or of another length than ``grasps``.
    """
    from graspkit.data.labels import hand_lowest_point
    from graspkit.pipeline.selection import (
        closing_region_counts,
        cloud_collision_counts,
        other_contact_counts,
        table_plane_depth,
    )

    n = len(grasps)
    missing = [k for k in ("n_x", "p", "d", "w", "phi") if k not in fields]
    if missing:
        raise ConfigError(f"rank_features: fields {missing} missing (a MonoGraspNet representation is needed)")
    f = {k: np.asarray(fields[k], dtype=np.float64) for k in ("n_x", "p", "d", "w", "phi")}
    if any(len(v) != n for v in f.values()) or len(scores) != n:
        raise ConfigError(f"rank_features: fields and scores must have {n} rows (the grasps)")
    out = np.zeros((n, len(RANK_FEATURES)), dtype=np.float64)
    if n == 0:
        return out
    K = ctx.intrinsics
    T = np.asarray(ctx.T_base_from_cam, dtype=np.float64)
    up = np.asarray(ctx.platform_normal, dtype=np.float64)
    up = up / np.linalg.norm(up)
    p = f["p"]
    ray = K.unproject(p, np.ones(n)) @ T[:3, :3].T  # K^-1 [u, v, 1]^T, base frame
    ray_n = ray / np.linalg.norm(ray, axis=-1, keepdims=True)
    plane = table_plane_depth(K, T, up, table_height, pixels=p)
    poses = np.asarray(grasps.poses, dtype=np.float64)
    R = poses[:, :3, :3]
    p1 = T[:3, 3] + f["d"][:, None] * ray
    centre = np.asarray(grasps.centers(gripper), dtype=np.float64)
    diffs = p[:, None, :] - p[None, :, :]
    near = (np.sum(diffs**2, axis=-1) <= DENSITY_RADIUS_PX**2).sum(axis=1) - 1
    cols = {
        "score": np.asarray(scores, dtype=np.float64),
        "rank_fraction": np.arange(n) / max(n, 1),
        "density": near / max(n - 1, 1),
        "d": f["d"],
        "w": f["w"],
        "tilt": np.abs(f["phi"] - math.pi / 2),
        "n_x_cam_x": f["n_x"][:, 0],
        "n_x_cam_y": f["n_x"][:, 1],
        "n_x_cam_z": f["n_x"][:, 2],
        "plane_depth": plane,
        "depth_ratio": np.where(plane > 0, f["d"] / np.where(plane > 0, plane, 1.0), 0.0),
        "p1_height": p1 @ up - table_height,
        "centre_height": centre @ up - table_height,
        "ray_x": np.abs(np.einsum("ni,ni->n", ray_n, R[:, :, 0])),
        "ray_y": np.abs(np.einsum("ni,ni->n", ray_n, R[:, :, 1])),
        "ray_z": np.abs(np.einsum("ni,ni->n", ray_n, R[:, :, 2])),
        "approach_up": R[:, :, 2] @ up,
        "hand_clearance": hand_lowest_point(poses, np.full(n, gripper.max_width), gripper, up) - table_height,
    }
    if dense_depth is not None:
        dd = np.asarray(dense_depth, dtype=np.float64)
        if dd.shape != (n, len(SPREAD_OFFSETS_PX)):
            raise ConfigError(f"rank_features: dense_depth must be ({n}, {len(SPREAD_OFFSETS_PX)}), got {dd.shape}")
        cols["dense_minus_contact"] = dd[:, 0] - f["d"]
        cols["dense_spread"] = dd.std(axis=1)
    if surface is not None:
        pts = np.asarray(surface, dtype=np.float64).reshape(-1, 3)
        cols["surface_swept"] = np.log1p(cloud_collision_counts(grasps, pts, gripper, sweep=pregrasp_offset))
        cols["surface_at_grasp"] = np.log1p(cloud_collision_counts(grasps, pts, gripper))
        cols["closing_support"] = np.log1p(closing_region_counts(grasps, pts, gripper))
    cols["contacts_swept"] = np.log1p(other_contact_counts(grasps, gripper, sweep=pregrasp_offset))
    for j, name in enumerate(RANK_FEATURES):
        if name in cols:
            out[:, j] = cols[name]
    if not np.all(np.isfinite(out)):
        bad = sorted({RANK_FEATURES[j] for j in np.flatnonzero(~np.isfinite(out).all(axis=0))})
        raise ConfigError(f"rank_features: non-finite features {bad}")
    return out


def feature_columns(names: Sequence[str]) -> np.ndarray:
    """``(len(names),)`` int: the column of each name in :data:`RANKER_INPUTS` (for names of
    :data:`RANK_FEATURES`, also their column in ``rank_features(...)``).

    Raises:
        ConfigError: an empty list, an unknown name or a repeated one.
    """
    names = [str(n) for n in names]
    unknown = [n for n in names if n not in RANKER_INPUTS]
    if not names or unknown or len(set(names)) != len(names):
        raise ConfigError(
            f"ranker features: expected distinct names of {list(RANK_FEATURES)} or their twins "
            f"<name>_{{{','.join(RELATIVE_KINDS)}}}, got {names}"
        )
    return np.array([RANKER_INPUTS.index(n) for n in names], dtype=np.int64)


def image_relative_features(x: np.ndarray, group: np.ndarray | None = None) -> np.ndarray:
    """The image-relative twins of features ``x (N, F)``: ``(N, 2 F)`` float64, ``[x - median, rank]``.

    Within each group (one image's grasps; ``group (N,)`` int, or None: all rows one image), for
    every column ``c``: ``x[:, c]`` minus the group's median of it (the mean of the two middle
    values for an even count), and its average rank in the group (0 = smallest; tied values share
    the mean of their ranks) divided by ``n_g - 1`` (``0.5`` where ``n_g = 1``: a lone grasp, like
    a group of equal values, sits in the middle). The order of the rows does not matter (ties are
    averaged, never broken by position). Vectorised: one ``lexsort`` per column over all groups.

    A ranker reads these to compare a grasp with the others of its image (is it deeper than most,
    closer to the table, better supported?), which the absolute features of one grasp cannot say.

    Raises:
        RankerError: ``x`` not 2-D, ``group`` of another length, or non-finite values.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2:
        raise RankerError(f"image_relative_features: x must be (N, F), got shape {x.shape}")
    n, f = x.shape
    g = np.zeros(n, dtype=np.int64) if group is None else np.asarray(group).reshape(-1)
    if len(g) != n:
        raise RankerError(f"image_relative_features: group has {len(g)} rows, x has {n}")
    if not np.all(np.isfinite(x)):
        raise RankerError("image_relative_features: non-finite features")
    out = np.zeros((n, 2 * f), dtype=np.float64)
    if n == 0 or f == 0:
        return out
    # every column at once: rows sorted by group, then by the column's value (a per-column lexsort)
    by_value = np.argsort(x, axis=0, kind="stable")  # (n, f)
    order = np.take_along_axis(by_value, np.argsort(g[by_value], axis=0, kind="stable"), axis=0)
    v, gs = np.take_along_axis(x, order, axis=0), g[order]
    idx = np.arange(n)[:, None]
    edge = gs[1:] != gs[:-1]
    ones = np.ones((1, f), dtype=bool)
    new_group = np.vstack([ones, edge])
    start = np.maximum.accumulate(np.where(new_group, idx, 0), axis=0)  # first row of each row's group
    end = np.minimum.accumulate(np.where(np.vstack([edge, ones]), idx, n)[::-1], axis=0)[::-1]  # last row
    size = end - start + 1
    cols = np.arange(f)[None, :]
    median = 0.5 * (v[start + (size - 1) // 2, cols] + v[start + size // 2, cols])
    new_run = new_group | np.vstack([ones, v[1:] != v[:-1]])  # runs of equal values within a group
    first = np.maximum.accumulate(np.where(new_run, idx, 0), axis=0)
    last = np.minimum.accumulate(np.where(np.vstack([new_run[1:], ones]), idx, n)[::-1], axis=0)[::-1]
    rank = 0.5 * (first + last) - start
    frac = np.where(size > 1, rank / np.maximum(size - 1, 1), 0.5)
    np.put_along_axis(out[:, :f], order, v - median, axis=0)
    np.put_along_axis(out[:, f:], order, frac, axis=0)
    return out


def ranker_inputs(x: np.ndarray, names: Sequence[str], group: np.ndarray | None = None) -> np.ndarray:
    """``(N, len(names))``: the named :data:`RANKER_INPUTS` of grasps with features ``x (N, len(RANK_FEATURES))``
    (:func:`rank_features` rows; ``group`` as in :func:`image_relative_features`, None = one image).

    Raises:
        ConfigError: names that are not :data:`RANKER_INPUTS`.
        RankerError: ``x`` without :data:`RANK_FEATURES`' columns.
    """
    cols = feature_columns(names)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != len(RANK_FEATURES):
        raise RankerError(f"ranker_inputs: x must be (N, {len(RANK_FEATURES)}) rank features, got {x.shape}")
    if np.all(cols < len(RANK_FEATURES)):
        return x[:, cols]
    return np.hstack([x, image_relative_features(x, group)])[:, cols]


class GraspRanker(nn.Module):
    """``P(success)`` of a grasp from its :data:`RANKER_INPUTS`: standardisation (the training set's
    mean and std, buffers) then an MLP ``F -> hidden -> hidden -> 1`` (ReLU); :meth:`forward` gives
    logits, :meth:`probability` the sigmoid as numpy float64 (of its inputs), :meth:`score_image`
    the same from one image's :func:`rank_features` rows (what the pipeline calls).

    Args:
        features: the inputs it reads, in its column order: distinct names of :data:`RANKER_INPUTS`
            (e.g. :data:`RANK_FEATURES`, a subset of them for an ablation, or with their
            image-relative twins); :attr:`columns` are their indices in :data:`RANKER_INPUTS`.
        hidden: width of the hidden layers.

    Raises:
        ConfigError: an unknown or repeated feature name, or a bad ``hidden``.
    """

    kind: ClassVar[str] = "mlp"

    def __init__(self, features: Sequence[str] = RANK_FEATURES, hidden: int = 32) -> None:
        super().__init__()
        if isinstance(hidden, bool) or not isinstance(hidden, int) or hidden < 1:
            raise ConfigError(f"GraspRanker: hidden must be a positive integer, got {hidden!r}")
        self.features = tuple(str(f) for f in features)
        self.columns = feature_columns(self.features)
        self.hidden = int(hidden)
        F = len(self.features)
        self.register_buffer("mean", torch.zeros(F, dtype=torch.float64))
        self.register_buffer("std", torch.ones(F, dtype=torch.float64))
        self.net = nn.Sequential(nn.Linear(F, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                                 nn.Linear(hidden, 1)).double()  # fmt: skip

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, F)`` features -> ``(N,)`` logits."""
        return self.net((x.double() - self.mean) / self.std)[:, 0]

    @torch.no_grad()
    def probability(self, x: np.ndarray) -> np.ndarray:
        """``(N, F)`` features -> ``(N,)`` ``P(success)`` in ``[0, 1]``."""
        if x.ndim != 2 or x.shape[1] != len(self.features):
            raise ConfigError(f"GraspRanker: expected (N, {len(self.features)}) features, got {x.shape}")
        if len(x) == 0:
            return np.zeros(0)
        return torch.sigmoid(self(torch.as_tensor(x, dtype=torch.float64))).numpy()

    def score_image(self, x: np.ndarray) -> np.ndarray:
        """``(N,)`` ``P(success)`` of one image's grasps from their :func:`rank_features` rows ``(N, F)``."""
        return self.probability(ranker_inputs(x, self.features))


class TreeRanker:
    """``P(success)`` of a grasp from its :data:`RANKER_INPUTS` by gradient-boosted regression trees:
    ``sigmoid(baseline + sum_t value_t(leaf_t(x)))``, evaluated in numpy (no scikit-learn at
    inference; :func:`fit_tree_ranker` trains one with scikit-learn's
    ``HistGradientBoostingClassifier`` and converts it).

    The ``T`` trees are padded to ``M`` nodes each; node ``j`` of tree ``t`` sends ``x`` to
    ``left[t, j]`` if ``x[feature[t, j]] <= threshold[t, j]``, else to ``right[t, j]`` (scikit-learn's
    rule for values that are not missing; rank features are never NaN). A leaf (and a padding node)
    points to itself and carries ``value[t, j]``; ``depth`` steps from the roots reach every leaf.
    Every tree is traversed at once for all grasps: ``depth`` vectorised gathers of ``(T, N)``.

    Args:
        features: the inputs it reads (distinct names of :data:`RANKER_INPUTS`), in column order.
        feature, threshold, left, right, value: ``(T, M)`` node arrays (int64, float64, int64,
            int64, float64).
        baseline: the raw score before the trees (log-odds of the prior).

    Raises:
        RankerError: arrays of other shapes or dtypes, child indices out of range or not after
            their parent (a tree must be acyclic), a split on a column the ranker does not read,
            non-finite values.
    """

    kind: ClassVar[str] = "trees"
    ARRAYS: ClassVar[tuple[str, ...]] = ("feature", "threshold", "left", "right", "value")

    def __init__(self, features: Sequence[str], feature: np.ndarray, threshold: np.ndarray, left: np.ndarray,
                 right: np.ndarray, value: np.ndarray, baseline: float) -> None:  # fmt: skip
        self.features = tuple(str(f) for f in features)
        try:
            self.columns = feature_columns(self.features)
        except ConfigError as exc:
            raise RankerError(str(exc)) from exc
        arrays = {"feature": feature, "threshold": threshold, "left": left, "right": right, "value": value}
        arrays = {k: np.asarray(v) for k, v in arrays.items()}
        shape = arrays["feature"].shape
        if len(shape) != 2 or shape[1] < 1 or any(a.shape != shape for a in arrays.values()):
            raise RankerError(f"TreeRanker: node arrays must share one (T, M) shape, got "
                              f"{ {k: a.shape for k, a in arrays.items()} }")  # fmt: skip
        for k in ("feature", "left", "right"):
            if not np.issubdtype(arrays[k].dtype, np.integer):
                raise RankerError(f"TreeRanker: {k} must be integers, got {arrays[k].dtype}")
        self.feature = arrays["feature"].astype(np.int64)
        self.left = arrays["left"].astype(np.int64)
        self.right = arrays["right"].astype(np.int64)
        self.threshold = arrays["threshold"].astype(np.float64)
        self.value = arrays["value"].astype(np.float64)
        self.baseline = float(baseline)
        T, M = shape
        node = np.arange(M)[None, :]
        leaf = (self.left == node) & (self.right == node)
        split = ~leaf
        if np.any((self.left < 0) | (self.left >= M) | (self.right < 0) | (self.right >= M)):
            raise RankerError("TreeRanker: child index out of range")
        if np.any(split & ((self.left <= node) | (self.right <= node))):
            raise RankerError("TreeRanker: a split's children must come after it (acyclic trees)")
        if np.any(split & ((self.feature < 0) | (self.feature >= len(self.features)))):
            raise RankerError(f"TreeRanker: a split reads a column outside the ranker's {len(self.features)} inputs")
        if not (np.all(np.isfinite(self.threshold[split])) and np.all(np.isfinite(self.value))
                and math.isfinite(self.baseline)):  # fmt: skip
            raise RankerError("TreeRanker: non-finite thresholds, values or baseline")
        self.feature = np.where(split, self.feature, 0)
        # depth: the longest root-to-leaf path (children come after parents, so one forward pass)
        level = np.zeros((T, M), dtype=np.int64)
        for j in range(M):
            s = split[:, j]
            for child in (self.left[:, j], self.right[:, j]):
                rows = np.flatnonzero(s)
                level[rows, child[rows]] = np.maximum(level[rows, child[rows]], level[rows, j] + 1)
        self.depth = int(level.max(initial=0))
        # the walk of decision(): trees deepest first, so level k only steps the trees deeper than k
        # (a leaf is its own child, so stepping a tree that reached its leaves would change nothing),
        # with each tree's nodes numbered flat (tree t's node j is t M + j) for one-axis gathers
        tree_depth = level.max(axis=1) if M else np.zeros(T, dtype=np.int64)
        order = np.argsort(-tree_depth, kind="stable")
        flat = (np.arange(T)[:, None] * M).astype(np.int64)
        self._walk_order = np.argsort(order)  # sorted row -> back to the saved tree order
        self._walk_active = [int((tree_depth[order] > k).sum()) for k in range(self.depth)]
        self._walk_feature = self.feature[order].ravel()
        self._walk_threshold = self.threshold[order].ravel()
        self._walk_left = (self.left[order] + flat).ravel()
        self._walk_right = (self.right[order] + flat).ravel()
        self._walk_value = self.value[order].ravel()

    def decision(self, x: np.ndarray, chunk: int = 4096) -> np.ndarray:
        """``(N,)`` raw scores (log-odds) of inputs ``x (N, len(features))``."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != len(self.features):
            raise ConfigError(f"TreeRanker: expected (N, {len(self.features)}) inputs, got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise RankerError("TreeRanker: non-finite inputs")
        T, M = self.feature.shape
        F = x.shape[1]
        out = np.empty(len(x))
        for a in range(0, len(x), chunk):
            xc = np.ascontiguousarray(x[a : a + chunk]).ravel()
            n = len(xc) // max(F, 1)
            row = np.arange(n)[None, :] * F  # row i's inputs start at i F in xc
            node = np.repeat(np.arange(T, dtype=np.int64) * M, n).reshape(T, n)  # every tree's root
            for active in self._walk_active:  # trees deeper than this level, deepest first
                at = node[:active]
                go_left = xc[row + self._walk_feature[at]] <= self._walk_threshold[at]
                node[:active] = np.where(go_left, self._walk_left[at], self._walk_right[at])
            # summed in the saved tree order, so the result does not depend on the walk's order
            out[a : a + chunk] = self.baseline + self._walk_value[node[self._walk_order]].sum(axis=0)
        return out

    def probability(self, x: np.ndarray) -> np.ndarray:
        """``(N,)`` ``P(success)`` in ``[0, 1]`` of inputs ``x (N, len(features))``."""
        z = self.decision(x)
        return np.exp(-np.logaddexp(0.0, -z))  # sigmoid, without overflow

    def score_image(self, x: np.ndarray) -> np.ndarray:
        """``(N,)`` ``P(success)`` of one image's grasps from their :func:`rank_features` rows ``(N, F)``."""
        return self.probability(ranker_inputs(x, self.features))

    def arrays(self) -> dict[str, np.ndarray]:
        """The node arrays and ``baseline`` (shape ``(1,)``), as saved."""
        d = {k: getattr(self, k) for k in self.ARRAYS}
        d["baseline"] = np.array([self.baseline])
        return d

    @classmethod
    def from_sklearn(cls, model: Any, features: Sequence[str]) -> TreeRanker:
        """Convert a fitted binary ``sklearn.ensemble.HistGradientBoostingClassifier`` without
        categorical features (its trees' node records; checked against its ``decision_function`` by
        the tests)."""
        predictors = [p for it in model._predictors for p in it]
        if getattr(model, "n_trees_per_iteration_", 1) != 1:
            raise RankerError("TreeRanker.from_sklearn: a binary classifier is needed")
        M = max(len(p.nodes) for p in predictors)
        T = len(predictors)
        feature = np.zeros((T, M), np.int64)
        threshold = np.zeros((T, M))
        value = np.zeros((T, M))
        left = np.tile(np.arange(M), (T, 1))
        right = left.copy()
        for t, p in enumerate(predictors):
            nd = p.nodes
            if np.any(nd["is_categorical"]):
                raise RankerError("TreeRanker.from_sklearn: categorical splits are not supported")
            m = len(nd)
            split = ~nd["is_leaf"].astype(bool)
            feature[t, :m] = np.where(split, nd["feature_idx"], 0)
            threshold[t, :m] = np.where(split, nd["num_threshold"], 0.0)
            value[t, :m] = np.where(split, 0.0, nd["value"])
            left[t, :m] = np.where(split, nd["left"], np.arange(m))
            right[t, :m] = np.where(split, nd["right"], np.arange(m))
        baseline = float(np.asarray(model._baseline_prediction).reshape(-1)[0])
        return cls(features, feature, threshold, left, right, value, baseline)


def _training_data(x: np.ndarray, y: np.ndarray, features: Sequence[str], who: str) -> tuple[np.ndarray, np.ndarray]:
    """``x (N, len(features))`` float64 and ``y (N,)`` int64 outcomes of a ranker fit, checked.

    Raises:
        RankerError: shapes that disagree, non-finite inputs, or outcomes of one class only.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y).reshape(-1).astype(np.int64)
    if x.ndim != 2 or x.shape[0] != y.shape[0] or x.shape[1] != len(features):
        raise RankerError(f"{who}: inputs {x.shape} and outcomes {y.shape} disagree ({len(features)} inputs)")
    if not np.all(np.isfinite(x)):
        raise RankerError(f"{who}: non-finite inputs")
    if not (0 < y.sum() < len(y)):
        raise RankerError(f"{who}: need successes and failures, got {int(y.sum())} of {len(y)}")
    return x, y


def fit_ranker(
    x: np.ndarray,
    y: np.ndarray,
    *,
    hidden: int = 32,
    epochs: int = 1000,
    lr: float = 3e-3,
    weight_decay: float = 1e-4,
    seed: int = 0,
    features: Sequence[str] = RANK_FEATURES,
) -> GraspRanker:
    """Train a :class:`GraspRanker` on features ``x (N, F)`` and outcomes ``y (N,)`` (1 = success):
    full-batch Adam on the mean binary cross-entropy, deterministic for ``seed``.

    Raises:
        RankerError: shapes that disagree, non-finite features, or outcomes of one class only.
    """
    x, y = _training_data(x, y, features, "fit_ranker")
    y = y.astype(np.float64)
    torch.manual_seed(seed)
    model = GraspRanker(features, hidden=hidden)
    model.mean.copy_(torch.as_tensor(x.mean(axis=0)))
    model.std.copy_(torch.as_tensor(np.maximum(x.std(axis=0), 1e-6)))
    xt, yt = torch.as_tensor(x), torch.as_tensor(y)
    opt = torch.optim.Adam(model.net.parameters(), lr=lr, weight_decay=weight_decay)
    loss_fn = nn.BCEWithLogitsLoss()
    model.train()
    for _ in range(epochs):
        opt.zero_grad()
        loss = loss_fn(model(xt), yt)
        loss.backward()
        opt.step()
    return model.eval()


TREE_DEFAULTS: dict[str, Any] = {"max_iter": 300, "learning_rate": 0.05, "max_leaf_nodes": 31,
                                 "min_samples_leaf": 50, "l2_regularization": 1.0}  # fmt: skip
"""The shipped tree rankers' settings (:func:`fit_tree_ranker`; chosen on held-out library seeds,
graspkit/assets/model/README.md)."""


def fit_tree_ranker(
    x: np.ndarray,
    y: np.ndarray,
    *,
    features: Sequence[str],
    seed: int = 0,
    **settings: Any,
) -> TreeRanker:
    """Train a :class:`TreeRanker` on inputs ``x (N, len(features))`` and outcomes ``y (N,)`` (1 =
    success): scikit-learn's ``HistGradientBoostingClassifier`` (binary log-loss, no early stopping,
    so every fit runs ``max_iter`` rounds on all of ``x``), :data:`TREE_DEFAULTS` unless ``settings``
    overrides them; deterministic for ``seed``.

    Raises:
        RankerError: shapes that disagree, non-finite inputs, outcomes of one class only.
        ConfigError: a setting that is not one of :data:`TREE_DEFAULTS`.
    """
    x, y = _training_data(x, y, features, "fit_tree_ranker")
    unknown = sorted(set(settings) - set(TREE_DEFAULTS))
    if unknown:
        raise ConfigError(f"fit_tree_ranker: unknown settings {unknown}; expected {sorted(TREE_DEFAULTS)}")
    from sklearn.ensemble import HistGradientBoostingClassifier

    model = HistGradientBoostingClassifier(**{**TREE_DEFAULTS, **settings}, early_stopping=False, random_state=seed)
    model.fit(x, y)
    return TreeRanker.from_sklearn(model, features)


# --------------------------------------------------------------------------------------------- files


def save_ranker(model: GraspRanker | TreeRanker, directory: str | os.PathLike,
                info: Mapping[str, Any] | None = None) -> Path:  # fmt: skip
    """Write ``ranker.safetensors`` and ``ranker.json`` (kind, inputs, the MLP's width or the trees'
    count, sha256 of the weights, ``info``) into ``directory`` (created), each atomically; returns
    the directory."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "kind": model.kind, "features": list(model.features)}
    if isinstance(model, TreeRanker):
        from safetensors.numpy import save as save_np

        data = save_np({k: np.ascontiguousarray(v) for k, v in model.arrays().items()})
        doc["trees"] = int(model.feature.shape[0])
    else:
        from safetensors.torch import save

        data = save({k: v.contiguous() for k, v in model.state_dict().items()})
        doc["hidden"] = model.hidden
    doc.update({"weights_sha256": sha256_hex(data), "info": dict(info or {})})
    atomic_write_bytes(d / "ranker.safetensors", data)
    atomic_write_bytes(d / "ranker.json", json.dumps(doc, indent=2, sort_keys=True).encode())
    return d


def load_ranker(directory: str | os.PathLike) -> GraspRanker | TreeRanker:
    """The ranker saved in ``directory`` (:func:`save_ranker`; a file without ``kind`` is an MLP, as
    every ranker before the trees), its weights' sha256 checked.

    Raises:
        RankerError: missing or unreadable files, another format or kind, a digest mismatch,
            inputs that are not names of :data:`RANKER_INPUTS`, malformed trees.
    """
    d = Path(directory)
    try:
        doc = json.loads((d / "ranker.json").read_text())
        data = (d / "ranker.safetensors").read_bytes()
    except (OSError, ValueError) as exc:
        raise RankerError(f"{d}: no readable ranker ({exc})") from exc
    if doc.get("format") != FORMAT or doc.get("version") != VERSION:
        raise RankerError(f"{d / 'ranker.json'}: not a {FORMAT} version {VERSION} file")
    if sha256_hex(data) != doc.get("weights_sha256"):
        raise RankerError(f"{d / 'ranker.safetensors'}: sha256 does not match ranker.json")
    kind = doc.get("kind", GraspRanker.kind)
    if kind == TreeRanker.kind:
        from safetensors.numpy import load as load_np

        try:
            arrays = load_np(data)
            missing = [k for k in (*TreeRanker.ARRAYS, "baseline") if k not in arrays]
            if missing:
                raise RankerError(f"{d / 'ranker.safetensors'}: arrays {missing} missing")
            return TreeRanker(doc["features"], *(arrays[k] for k in TreeRanker.ARRAYS),
                              baseline=float(arrays["baseline"].reshape(-1)[0]))  # fmt: skip
        except RankerError as exc:
            raise RankerError(f"{d}: {exc}") from exc
        except (KeyError, ValueError, IndexError) as exc:
            raise RankerError(f"{d / 'ranker.safetensors'}: {exc}") from exc
    if kind != GraspRanker.kind:
        raise RankerError(f"{d / 'ranker.json'}: unknown ranker kind {kind!r}; expected 'mlp' or 'trees'")
    from safetensors.torch import load

    try:
        model = GraspRanker(doc["features"], hidden=int(doc["hidden"]))
    except ConfigError as exc:
        raise RankerError(f"{d}: the ranker's features are not of this version ({exc})") from exc
    try:
        model.load_state_dict(load(data), strict=True)
    except (RuntimeError, ValueError) as exc:
        raise RankerError(f"{d / 'ranker.safetensors'}: {exc}") from exc
    return model.eval()


def save_rank_data(path: str | os.PathLike, x: np.ndarray, y: np.ndarray, group: np.ndarray) -> Path:
    """Write ``x (N, F)`` features, ``y (N,)`` outcomes and ``group (N,)`` image ids atomically as npz."""
    import io

    p = Path(path)
    buf = io.BytesIO()
    np.savez(buf, x=np.asarray(x, np.float64), y=np.asarray(y, np.int8), group=np.asarray(group, np.int64),
             features=np.array(RANK_FEATURES))  # fmt: skip
    atomic_write_bytes(p, buf.getvalue())
    return p


def load_rank_data(paths: Sequence[str | os.PathLike]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, y, group)`` of rank-data files concatenated (groups made distinct across files).

    Raises:
        RankerError: a file that is missing, unreadable or has other features.
    """
    xs, ys, gs = [], [], []
    offset = 0
    for path in paths:
        try:
            with np.load(path) as z:
                if tuple(str(s) for s in z["features"]) != RANK_FEATURES:
                    raise RankerError(f"{path}: features {list(z['features'])} are not {list(RANK_FEATURES)}")
                x, y, g = z["x"], z["y"], z["group"]
        except (OSError, KeyError, ValueError) as exc:
            raise RankerError(f"{path}: not a rank-data file ({exc})") from exc
        xs.append(x)
        ys.append(y)
        gs.append(g + offset)
        offset += int(g.max(initial=-1)) + 1
    if not xs:
        raise RankerError("load_rank_data: no files")
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)


def top_k_success(prob: np.ndarray, y: np.ndarray, group: np.ndarray, k: int = 5) -> float:
    """Mean over groups of the success rate of the ``k`` highest-``prob`` grasps (a group with fewer
    counts its missing grasps as failures, as the protocol does; equal ``prob`` keep their row
    order). Vectorised: one ``lexsort``."""
    prob, y, group = np.asarray(prob, np.float64), np.asarray(y, np.float64), np.asarray(group).reshape(-1)
    if len(group) == 0:
        return 0.0
    order = np.lexsort((np.arange(len(group)), -prob, group))
    gs = group[order]
    start = np.r_[True, gs[1:] != gs[:-1]]
    first = np.maximum.accumulate(np.where(start, np.arange(len(gs)), 0))
    top = (np.arange(len(gs)) - first) < k
    _, inv = np.unique(gs, return_inverse=True)
    hits = np.bincount(inv, weights=y[order] * top)
    return float(np.mean(hits / k))


def tree_settings(pairs: Sequence[str]) -> dict[str, Any]:
    """``["max_iter=600", "learning_rate=0.1"]`` -> ``{"max_iter": 600, "learning_rate": 0.1}``: the
    ``fit --set`` overrides of :data:`TREE_DEFAULTS`, each value of its default's type (``int`` or
    ``float``).

    Raises:
        ConfigError: a pair without ``=``, a key not in :data:`TREE_DEFAULTS`, or a value that is not
            a number of the default's type.
    """
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        key = key.strip()
        if not sep:
            raise ConfigError(f"--set {pair!r}: expected KEY=VALUE")
        if key not in TREE_DEFAULTS:
            raise ConfigError(f"--set {pair!r}: unknown setting {key!r}; expected one of {sorted(TREE_DEFAULTS)}")
        kind = type(TREE_DEFAULTS[key])
        try:
            out[key] = kind(value) if kind is float else int(value)
        except ValueError:
            raise ConfigError(f"--set {pair!r}: {key} takes a {kind.__name__}, got {value!r}") from None
    return out


def _main(argv: Sequence[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(
        prog="python -m graspkit.pipeline.ranking",
        description="Train a grasp ranker on rank-data files (graspkit evaluate rank_data=true).",
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    fit = sub.add_parser("fit", help="train and write <out>/ranker.{json,safetensors}")
    fit.add_argument("data", nargs="+")
    fit.add_argument("--out", required=True, help="a model directory (the ranker goes to its ranker/ folder)")
    fit.add_argument("--model", choices=("trees", "mlp"), default="trees",
                     help="gradient-boosted trees (TreeRanker, the shipped kind) or the MLP (GraspRanker)")  # fmt: skip
    fit.add_argument("--inputs", choices=("relative", "base"), default="relative",
                     help="the rank features and their image-relative twins, or the rank features alone")  # fmt: skip
    fit.add_argument("--hidden", type=int, default=32, help="MLP width")
    fit.add_argument("--epochs", type=int, default=1000, help="MLP epochs (full batch)")
    fit.add_argument("--seed", type=int, default=0)
    fit.add_argument("--test", nargs="*", default=[], help="rank-data files only reported on (e.g. other seeds)")
    fit.add_argument("--drop", default="", help="comma-separated features the ranker does not read, with their twins")
    fit.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help=f"a tree setting instead of its default (repeatable; {sorted(TREE_DEFAULTS)})")  # fmt: skip
    args = ap.parse_args(argv)
    overrides = tree_settings(args.set)
    drop = [f for f in args.drop.split(",") if f]
    unknown = [f for f in drop if f not in RANK_FEATURES]
    if unknown:
        raise ConfigError(f"--drop: unknown features {unknown}; expected names of {list(RANK_FEATURES)}")
    base = [f for f in RANK_FEATURES if f not in drop]
    names = base + ([f"{f}_{k}" for k in RELATIVE_KINDS for f in base] if args.inputs == "relative" else [])
    x, y, g = load_rank_data(args.data)
    groups = np.unique(g)
    xi = ranker_inputs(x, names, g)
    model: GraspRanker | TreeRanker
    if args.model == "trees":
        model = fit_tree_ranker(xi, y, features=names, seed=args.seed, **overrides)
        settings: dict[str, Any] = {**TREE_DEFAULTS, **overrides}
    else:
        if overrides:
            raise ConfigError(f"--set {sorted(overrides)}: tree settings, not for --model mlp")
        model = fit_ranker(xi, y, hidden=args.hidden, epochs=args.epochs, seed=args.seed, features=names)
        settings = {"hidden": args.hidden, "epochs": args.epochs}
    if args.test:
        xt, yt, gt = load_rank_data(args.test)
        p = model.probability(ranker_inputs(xt, names, gt))
        print(f"test files ({len(np.unique(gt))} images): top-5 success by detection score "
              f"{100 * top_k_success(xt[:, 0], yt, gt):.1f} %, by the ranker {100 * top_k_success(p, yt, gt):.1f} %, "
              f"best possible {100 * top_k_success(yt.astype(float), yt, gt):.1f} %")  # fmt: skip
    out = save_ranker(model, Path(args.out) / RANKER_DIR,
                      {"data": [str(d) for d in args.data], "n": len(y), "successes": int(y.sum()),
                       "model": args.model, "inputs": args.inputs, "settings": settings, "seed": args.seed,
                       "dropped": drop})  # fmt: skip
    print(f"wrote {out} ({len(y)} grasps, {int(y.sum())} successes, {len(groups)} images)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())

"""Contact depth from an object's footprint on the known table plane (a geometric depth cue).

A robot that knows ``T_base_from_cam`` and the table plane knows the 3-D point of every table pixel.
An object standing on the table touches it at its foot, and for an upright object the points of its
silhouette above a foot pixel lie on the vertical line through that foot point. So a contact ``P1``
on such a silhouette has a depth that follows from where the object's (foreground) mask, followed
down the image from the keypoint, meets the table:

1. the image direction of "down" at pixel ``p`` points away from the vertical vanishing point
   ``v ~ K R^T up`` (``R`` the camera-to-base rotation; exact and depth-free; straight down the image
   columns' direction where the vertical vanishes at infinity): :func:`down_directions`;
2. walk from ``p`` in that direction, one pixel a step, while the pixels belong to the mask (gaps of
   up to ``gap`` px bridged); where the walk leaves the mask is the foot ``f``: :func:`foot_pixels`;
3. ``F`` = the ray of ``f`` met with the table plane; ``P1`` = the point of the keypoint's ray
   closest to the vertical line ``F + h up`` (least squares in ``t, h``; exact when consistent); its
   camera z is the estimate: :func:`footprint_depth`.

Where the object is not upright, or the walk leaves it through a neighbour, the estimate is wrong,
so a pipeline takes it only where it agrees with its own depth within a tolerance
(:func:`combine_depths`). Conventions: pixels ``(u, v)`` = (column, row) at pixel centres; depths are
camera z in metres; ``up`` is the table's unit normal in the base frame, the table the plane
``up . x = height``. Measured in ``benchmarks/footprint_depth.py`` and end to end with the
pipeline's ``depth_cue`` (README, "Diagnosis ladder": the perturbed oracle).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "FOREGROUND_MIN_HEIGHT",
    "combine_depths",
    "down_directions",
    "foot_pixels",
    "footprint_depth",
    "foreground_from_depth",
]

FOREGROUND_MIN_HEIGHT = 0.001
"""m: a pixel of an exact depth map is foreground where its point stands more than this above the
table (:func:`foreground_from_depth`). The foot is the mask's lowest pixel, so the threshold biases
the footprint: a foot at height ``h`` meets the table behind the true foot, about ``h`` divided by
the tangent of the viewing ray's elevation further away (5 mm gave +7 mm on a standing box at the
default tabletop camera; 1 mm stays within the pixel quantisation)."""


def down_directions(uv: np.ndarray, K: np.ndarray, T: np.ndarray, up: np.ndarray) -> np.ndarray:
    """``(N, 2)`` unit image directions of "down" (towards the table along the vertical) at pixels
    ``uv (N, 2)``; ``K (3, 3)``, ``T (4, 4)`` = ``T_base_from_cam``, ``up (3,)`` base frame."""
    v = K @ (T[:3, :3].T @ up)  # homogeneous vanishing point of the vertical (camera frame)
    if abs(v[2]) < 1e-12:  # vanishing at infinity: every vertical line is parallel to (v0, v1)
        d = -np.tile(v[:2], (len(uv), 1))
    else:
        d = uv - v[:2] / v[2]  # away from the vanishing point of "up" ...
        if v[2] < 0:  # ... unless that point is behind the camera (then it is the image of "down")
            d = -d
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


def foot_pixels(uv: np.ndarray, down: np.ndarray, masks: np.ndarray, gap: int, max_steps: int = 400) -> np.ndarray:
    """``(N, 2)`` px: where each walk from ``uv (N, 2)`` along ``down (N, 2)`` leaves its mask.

    ``masks`` is one ``(H, W)`` bool mask for every walk or ``(N, H, W)``, one per walk. A walk's
    sample ``s`` is pixel ``round(uv + s * down)`` (``s = 0 .. max_steps - 1``; outside the image it is
    not in the mask). It must enter the mask within its first ``gap + 1`` samples, and it ends at the
    last mask sample ``s_last`` before the first run of ``gap + 1`` samples outside it; the foot is the
    point half a step beyond it, ``uv + (s_last + 0.5) * down``: the mask's edge lies somewhere
    between the last sample in it and the first outside, and the midpoint is the unbiased guess (the
    last sample itself was 1.5 px short, 8 mm too deep, on a ray-cast box,
    ``tests/pipeline/test_footprint.py``). Rows are NaN where a walk does not enter its mask.
    Vectorised over walks and samples (no Python loop).
    """
    uv, down = np.asarray(uv, dtype=np.float64), np.asarray(down, dtype=np.float64)
    masks = np.asarray(masks, dtype=bool)
    n = len(uv)
    H, W = masks.shape[-2:]
    if gap < 0 or max_steps < 1:
        raise ValueError(f"foot_pixels: gap must be >= 0 and max_steps >= 1, got {gap}, {max_steps}")
    steps = np.arange(max_steps)
    pu = uv[:, :1] + down[:, :1] * steps
    pv = uv[:, 1:] + down[:, 1:] * steps
    ui, vi = np.round(pu).astype(np.int64), np.round(pv).astype(np.int64)
    inside = (ui >= 0) & (ui < W) & (vi >= 0) & (vi < H)
    ui, vi = np.clip(ui, 0, W - 1), np.clip(vi, 0, H - 1)
    on = inside & (masks[vi, ui] if masks.ndim == 2 else masks[np.arange(n)[:, None], vi, ui])
    first = np.argmax(on, axis=1)
    entered = on.any(axis=1) & (first <= gap)
    # off_run[k, j]: samples j .. j + gap are all outside the mask (the walk is padded with outside)
    off = np.concatenate([~on, np.ones((n, gap + 1), dtype=bool)], axis=1)
    c = np.concatenate([np.zeros((n, 1), dtype=np.int64), np.cumsum(off, axis=1)], axis=1)
    off_run = (c[:, gap + 1 :] - c[:, : -(gap + 1)]) == gap + 1  # (n, max_steps + 1): j = max_steps is padding
    after = off_run & (np.arange(max_steps + 1)[None, :] > first[:, None])
    end = np.argmax(after, axis=1)  # the first break after the entry (the padding's, at the latest)
    last = end - 1
    out = np.full((n, 2), np.nan)
    rows = np.flatnonzero(entered)
    out[rows] = uv[rows] + (last[rows, None] + 0.5) * down[rows]  # the mask's edge: between last and last + 1
    return out


def footprint_depth(uv: np.ndarray, foot: np.ndarray, K: np.ndarray, T: np.ndarray, up: np.ndarray,
                    height: float = 0.0) -> np.ndarray:  # fmt: skip
    """``(N,)`` m: camera z of the point of each keypoint's ray nearest the vertical line through its
    foot pixel's table point (NaN where the foot is NaN or its ray misses the table in front of the
    camera)."""
    uv, foot = np.asarray(uv, dtype=np.float64), np.asarray(foot, dtype=np.float64)
    Kinv = np.linalg.inv(K)
    R, c = T[:3, :3], T[:3, 3]

    def rays(px: np.ndarray) -> np.ndarray:
        return (np.c_[px, np.ones(len(px))] @ Kinv.T) @ R.T  # base frame, camera z = 1

    rf = rays(np.nan_to_num(foot))
    denom = rf @ up
    ok = np.abs(denom) > 1e-12
    tf = np.where(ok, (height - c @ up) / np.where(ok, denom, 1.0), np.nan)
    tf = np.where(tf > 0, tf, np.nan)
    F = c + tf[:, None] * rf
    r = rays(uv)
    # min |c + t r - F - h up|^2 over (t, h)
    a11, a12, a22 = np.sum(r * r, axis=1), -(r @ up), float(up @ up)
    b1, b2 = np.sum((F - c) * r, axis=1), -((F - c) @ up)
    t = (b1 * a22 - a12 * b2) / (a11 * a22 - a12**2)
    return np.where(np.isnan(foot[:, 0]), np.nan, t)


def foreground_from_depth(depth: np.ndarray, K: np.ndarray, T: np.ndarray, up: np.ndarray,
                          height: float = 0.0, min_height: float = FOREGROUND_MIN_HEIGHT) -> np.ndarray:  # fmt: skip
    """``(H, W)`` bool: pixels of a z-depth map ``depth (H, W)`` (m, camera frame; 0 = no return)
    whose back-projected point stands more than ``min_height`` m above the table plane: the
    objects (with exact depth, the ground-truth foreground)."""
    z = np.asarray(depth, dtype=np.float64).reshape(np.shape(depth)[-2:])
    H, W = z.shape
    vs, us = np.mgrid[0:H, 0:W]
    rays = (np.stack([us, vs, np.ones_like(us)], axis=-1).reshape(-1, 3) @ np.linalg.inv(K).T) @ T[:3, :3].T
    h = (T[:3, 3] @ up) + z.reshape(-1) * (rays @ up) - height
    return ((z.reshape(-1) > 0) & (h > min_height)).reshape(H, W)


def combine_depths(footprint: np.ndarray, head: np.ndarray, tolerance: float, nearer_only: bool = False) -> np.ndarray:
    """``(N,)`` m: ``footprint`` where it is finite and within ``tolerance`` m of ``head``, else ``head``;
    with ``nearer_only`` only where it is also nearer the camera than ``head`` (it never deepens a
    contact: a contact too deep drives a camera-side approach into the object, one too near costs
    little; README, "Diagnosis ladder", the perturbed oracle)."""
    footprint, head = np.asarray(footprint, dtype=np.float64), np.asarray(head, dtype=np.float64)
    agree = np.isfinite(footprint) & (np.abs(footprint - head) <= tolerance)
    if nearer_only:
        agree &= footprint < head
    return np.where(agree, footprint, head)

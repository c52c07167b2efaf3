"""graspkit.pipeline.footprint: the vectorised walk against a loop written from its definition, the
foreground of a depth map, and the combination rule."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core.errors import ConfigError
from graspkit.pipeline.footprint import combine_depths, foot_pixels, foreground_from_depth


def _foot_reference(uv, down, masks, gap, max_steps=400):
    """One walk at a time: the mask samples ``s``; none within the first ``gap + 1`` -> NaN; else half
    a step beyond the last sample before the first jump of more than ``gap + 1`` between consecutive
    mask samples."""
    n = len(uv)
    H, W = masks.shape[-2:]
    out = np.full((n, 2), np.nan)
    for k in range(n):
        m = masks if masks.ndim == 2 else masks[k]
        s_on = []
        for s in range(max_steps):
            u, v = uv[k] + s * down[k]
            ui, vi = int(np.round(u)), int(np.round(v))
            if 0 <= ui < W and 0 <= vi < H and m[vi, ui]:
                s_on.append(s)
        if not s_on or s_on[0] > gap:
            continue
        last = s_on[-1]
        for a, b in itertools.pairwise(s_on):
            if b - a > gap + 1:
                last = a
                break
        out[k] = uv[k] + (last + 0.5) * down[k]
    return out


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    gap=st.integers(0, 3),
    per_walk=st.booleans(),
    density=st.floats(0.2, 0.9),
)
def test_foot_pixels_matches_the_loop_reference(seed, gap, per_walk, density):
    rng = np.random.default_rng(seed)
    H, W, n = 12, 15, 6
    masks = rng.random((n, H, W) if per_walk else (H, W)) < density
    uv = rng.uniform([-1, -1], [W, H], size=(n, 2))
    ang = rng.uniform(0, 2 * np.pi, size=n)
    down = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    got = foot_pixels(uv, down, masks, gap, max_steps=30)
    want = _foot_reference(uv, down, masks, gap, max_steps=30)
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_foot_pixels_hand_worked():
    """Column 1 holds mask rows 3-5, 8 and 10-11. Walking down from row 3 with gap 2 bridges the
    2-px hole (rows 6-7) and the 1-px one (row 9) and stops at row 11, where the image ends; with
    gap 0 it stops at row 5; the foot is half a step beyond (11.5, 5.5); a walk that starts outside
    the mask (column 0) never enters it."""
    m = np.zeros((14, 3), dtype=bool)
    m[3:6, 1] = True
    m[8, 1] = True
    m[10:12, 1] = True
    uv, down = np.array([[1.0, 3.0]]), np.array([[0.0, 1.0]])
    np.testing.assert_allclose(foot_pixels(uv, down, m, gap=2), [[1.0, 11.5]])
    np.testing.assert_allclose(foot_pixels(uv, down, m, gap=0), [[1.0, 5.5]])
    assert np.isnan(foot_pixels(np.array([[0.0, 0.0]]), down, m, gap=1)).all()  # never enters


def test_foreground_from_depth_hand_worked():
    """A camera 1 m above the table looking straight down (camera z = base -z): the optical centre's
    pixel at depth 1 m is the table (height 0), at 0.9 m a point 10 cm up, 0 m no return; with
    ``min_height`` 5 mm only the 10 cm one is foreground, a 4 mm-high point is not; at the default
    1 mm it is."""
    K = np.array([[100.0, 0, 1.0], [0, 100.0, 0.0], [0, 0, 1]])  # centre at (u, v) = (1, 0)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    depth = np.array([[1.0, 0.9, 0.0, 0.996]])
    up = np.array([0.0, 0.0, 1.0])
    # pixel (u=1, v=0) is the centre: depth 0.9 there; the others are off-centre but the height of a
    # point depends only on z for a camera looking straight down
    np.testing.assert_array_equal(foreground_from_depth(depth, K, T, up, min_height=0.005),
                                  [[False, True, False, False]])  # fmt: skip
    np.testing.assert_array_equal(foreground_from_depth(depth, K, T, up), [[False, True, False, True]])
    np.testing.assert_array_equal(foreground_from_depth(depth, K, T, up, height=-0.5, min_height=0.1),
                                  [[True, True, False, True]])  # fmt: skip


def test_combine_depths_takes_the_footprint_only_where_it_agrees():
    footprint = np.array([0.50, 0.55, np.nan, 0.485])
    head = np.array([0.51, 0.51, 0.60, 0.50])
    np.testing.assert_allclose(combine_depths(footprint, head, 0.02), [0.50, 0.51, 0.60, 0.485])


def _raycast_box_depth(K, T, H, W, lo, hi):
    """``(H, W)`` camera z of the nearest hit of each pixel's ray with the table z = 0 or the box
    ``[lo, hi]`` (base frame, standing on the table): slab intersection, exact."""
    vs, us = np.mgrid[0:H, 0:W]
    r = (np.stack([us, vs, np.ones_like(us)], -1).reshape(-1, 3) @ np.linalg.inv(K).T) @ T[:3, :3].T  # z_cam = 1
    c = T[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (np.asarray(lo) - c) / r, (np.asarray(hi) - c) / r
    t_near = np.nanmax(np.minimum(t1, t2), axis=1)
    t_far = np.nanmin(np.maximum(t1, t2), axis=1)
    box = np.where((t_near <= t_far) & (t_near > 0), t_near, np.inf)
    table = np.where(r[:, 2] < 0, -c[2] / r[:, 2], np.inf)
    return np.minimum(box, table).reshape(H, W)


def test_pipeline_footprint_depths_recover_a_standing_box_and_keep_the_head_elsewhere():
    """A 6 x 6 x 12 cm box on the table, seen from the default tabletop camera, its depth ray-cast
    exactly. A keypoint on its front face with a head depth 2 cm too deep gets the footprint's depth
    (within 6 mm of the truth: one pixel at the foot is about 5 mm of depth here, and the foot is
    quantised to the walk's pixel steps; 5.4 mm, against 8.0 mm with the last mask sample as the
    foot); one whose head depth is 10 cm off keeps it (beyond the 3 cm tolerance); a keypoint on
    the bare table keeps the head's depth (its walk never enters the mask). The field's shape is
    kept."""
    from types import SimpleNamespace

    import torch

    from graspkit.pipeline.pipeline import GraspPipeline
    from graspkit.testing import tabletop_context

    ctx = tabletop_context()
    K = np.asarray(ctx.intrinsics.K, dtype=np.float64)
    T = np.asarray(ctx.T_base_from_cam, dtype=np.float64)
    H, W = 240, 320
    depth = _raycast_box_depth(K, T, H, W, lo=(-0.03, -0.03, 0.0), hi=(0.03, 0.03, 0.12))
    # a point on the front face (y = -0.03, facing the camera at y = -0.45), 6 cm up
    P = np.array([0.0, -0.03, 0.06])
    cam = (P - T[:3, 3]) @ T[:3, :3]
    uv_box = (cam @ K.T)[:2] / cam[2]
    z_box = float(cam[2])
    uv_table = np.array([40.0, 220.0])
    z_table = depth[220, 40]
    kps = torch.as_tensor(np.stack([uv_box, uv_box, uv_table]))
    head = torch.tensor([[z_box + 0.02], [z_box + 0.10], [z_table + 0.01]], dtype=torch.float64)
    batch = {"depth": torch.as_tensor(depth[None, None]), "image": torch.zeros(1, 3, H, W),
             "K": torch.as_tensor(K[None]), "T_base_from_cam": torch.as_tensor(T[None]),
             "platform_normal": torch.tensor([[0.0, 0.0, 1.0]])}  # fmt: skip
    stub = SimpleNamespace(depth_cue="footprint_oracle", table_height=0.0, footprint_gap=2, footprint_tolerance=0.03,
                           gripper=ctx.gripper)  # fmt: skip
    out = GraspPipeline.footprint_depths(stub, batch, kps, torch.zeros(3, dtype=torch.long), head)
    assert out.shape == head.shape
    assert abs(float(out[0, 0]) - z_box) < 0.006
    assert float(out[1, 0]) == float(head[1, 0])
    assert float(out[2, 0]) == float(head[2, 0])
    with pytest.raises(ConfigError, match="ground-truth 'depth'"):
        GraspPipeline.footprint_depths(stub, {k: v for k, v in batch.items() if k != "depth"}, kps,
                                       torch.zeros(3, dtype=torch.long), head)  # fmt: skip


def test_combine_depths_nearer_only_never_deepens():
    """``nearer_only``: of two footprints within the tolerance, the one nearer the camera than the
    head is taken, the deeper one is not."""
    footprint = np.array([0.49, 0.52])
    head = np.array([0.50, 0.50])
    np.testing.assert_allclose(combine_depths(footprint, head, 0.03, nearer_only=True), [0.49, 0.50])
    np.testing.assert_allclose(combine_depths(footprint, head, 0.03), [0.49, 0.52])

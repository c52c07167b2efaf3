"""L2G codec: the trusted path (``validate=False``) and every evaluation form of the fused kernel
agree with the validated path and with the per-grasp reference loop."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.core import fused, se3
from graspkit.core.errors import DegenerateGraspError
from graspkit.core.grasps import grasp_pose_errors
from graspkit.testing import (
    assert_codec_out_buffers,
    assert_codec_paths_agree,
    random_tabletop_grasps,
    tabletop_context,
)
from graspkit_l2g import L2GRepresentation, l2g_axes
from graspkit_l2g.reference import decode_reference, encode_reference

REP = L2GRepresentation()
CTX = tabletop_context()


@pytest.mark.parametrize("n", [1, 7, 23])
@pytest.mark.parametrize("frame", ["camera", "base"])
def test_paths_agree_across_blocks(monkeypatch, n, frame):
    monkeypatch.setattr(fused, "BLOCK", 5)
    monkeypatch.setattr(fused, "TORCH_BLOCK", 4)
    assert_codec_paths_agree(REP, random_tabletop_grasps(n, np.random.default_rng(n), CTX, frame=frame), CTX)


def test_blocked_matches_reference_loop(monkeypatch):
    monkeypatch.setattr(fused, "BLOCK", 6)
    g = random_tabletop_grasps(40, np.random.default_rng(1), CTX)
    f = REP.encode(g, CTX, validate=False)
    ref = encode_reference(g, CTX)
    for k in ref:
        np.testing.assert_allclose(f[k], ref[k], atol=1e-9)
    dt, dr, dw = grasp_pose_errors(REP.decode(f, CTX, validate=False), decode_reference(ref, CTX), symmetric=False)
    assert dt.max() < 1e-12 and dr.max() < 1e-7 and dw.max() < 1e-15


def test_axes_are_orthonormal_and_follow_the_sign_rule():
    rng = np.random.default_rng(7)
    P1, P2 = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    P2[0] = P1[0] + [0.03, -0.01, 0.0]  # a horizontal contact axis: X . up = 0, L2G negates
    up = np.array([0.0, 0.0, 1.0])
    ax = l2g_axes(P1, P2, up)
    X_l2g = se3.normalize(P1 - (P1 + P2) / 2)
    X_l2g = np.where((X_l2g @ up <= 0)[:, None], -X_l2g, X_l2g)
    np.testing.assert_allclose(ax.X, X_l2g, atol=1e-12)
    R = np.stack([ax.X, ax.tY, ax.tZ], axis=-1)
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    assert np.all(ax.X @ up >= 0) and np.allclose(ax.tY @ up, 0.0)


def test_trusted_path_skips_checks_validated_path_keeps_them():
    g = random_tabletop_grasps(3, np.random.default_rng(3), CTX)
    f = REP.encode(g, CTX)
    f["P2"][1] = f["P1"][1] + [0.0, 0.0, 0.04]  # contact axis along the platform normal
    with pytest.raises(DegenerateGraspError, match=r"parallel to the platform normal.*\[1\]"):
        REP.decode(f, CTX)
    REP.decode(f, CTX, validate=False)  # the caller vouched: no check, no error


def test_float32_fields_decode_in_float32():
    g = random_tabletop_grasps(9, np.random.default_rng(2), CTX)
    f32 = {k: v.astype(np.float32) for k, v in REP.encode(g, CTX).items()}
    out = REP.decode(f32, CTX, validate=False)
    assert out.poses.dtype == np.float32 and out.contacts.dtype == np.float32 and out.widths.dtype == np.float32
    np.testing.assert_allclose(out.poses, g.poses, atol=1e-4)


@pytest.mark.parametrize("n", [1, 9, 23])
def test_out_buffers_match_the_default_path(monkeypatch, n):
    """``out=`` (decode: poses and contacts; encode: the fields) fills the caller's arrays with
    exactly the default path's results, across blocks; bad buffers are typed errors."""
    monkeypatch.setattr(fused, "BLOCK", 4)
    monkeypatch.setattr(fused, "TORCH_BLOCK", 5)
    assert_codec_out_buffers(REP, random_tabletop_grasps(n, np.random.default_rng(n), CTX, frame="base"), CTX)

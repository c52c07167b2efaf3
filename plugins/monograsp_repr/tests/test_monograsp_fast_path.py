"""MonoGraspNet codec: the trusted path (``validate=False``) and every evaluation form of the
fused kernel agree with the validated path and with the per-grasp reference loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from graspkit.core import fused
from graspkit.core.errors import DegenerateGraspError, FieldError
from graspkit.core.grasps import grasp_pose_errors
from graspkit.testing import (
    assert_codec_out_buffers,
    assert_codec_paths_agree,
    random_tabletop_grasps,
    tabletop_context,
)
from graspkit_monograsp import MonoGraspRepresentation
from graspkit_monograsp.reference import decode_reference, encode_reference

REP = MonoGraspRepresentation()
CTX = tabletop_context()


@pytest.mark.parametrize("n", [1, 7, 23])
@pytest.mark.parametrize("frame", ["camera", "base"])
def test_paths_agree_across_blocks(monkeypatch, n, frame):
    monkeypatch.setattr(fused, "BLOCK", 5)
    monkeypatch.setattr(fused, "TORCH_BLOCK", 4)
    assert_codec_paths_agree(REP, random_tabletop_grasps(n, np.random.default_rng(n), CTX, frame=frame), CTX)


@pytest.mark.parametrize("policy", ["clamp", "raise"])
def test_blocked_matches_reference_loop(monkeypatch, policy):
    monkeypatch.setattr(fused, "BLOCK", 6)
    ctx = replace(CTX, angle_policy=policy)
    g = random_tabletop_grasps(40, np.random.default_rng(1), ctx)
    f = REP.encode(g, ctx, validate=False)
    ref = encode_reference(g, ctx)
    for k in ref:
        np.testing.assert_allclose(f[k], ref[k], atol=1e-9)
    dt, dr, dw = grasp_pose_errors(REP.decode(f, ctx, validate=False), decode_reference(ref, ctx), symmetric=False)
    assert dt.max() < 1e-9 and dr.max() < 1e-7 and dw.max() < 1e-15


def test_clamped_angles_identical_on_both_paths(monkeypatch):
    """Infeasible angles (clamped) and the eps floor of beta give the same poses on both paths."""
    monkeypatch.setattr(fused, "BLOCK", 4)
    g = random_tabletop_grasps(11, np.random.default_rng(5), CTX)
    f = REP.encode(g, CTX)
    f["phi"] = np.linspace(-0.5, np.pi + 0.5, 11)
    a, b = REP.decode(f, CTX), REP.decode(f, CTX, validate=False)
    np.testing.assert_array_equal(a.poses, b.poses)


def test_float32_fields_decode_in_float32():
    g = random_tabletop_grasps(9, np.random.default_rng(2), CTX)
    f32 = {k: v.astype(np.float32) for k, v in REP.encode(g, CTX).items()}
    out = REP.decode(f32, CTX, validate=False)
    assert out.poses.dtype == np.float32 and out.contacts.dtype == np.float32
    np.testing.assert_allclose(out.poses, g.poses, atol=1e-4)


def test_trusted_path_skips_checks_validated_path_keeps_them():
    g = random_tabletop_grasps(3, np.random.default_rng(3), CTX)
    f = REP.encode(g, CTX)
    f["d"][2] = -1.0
    with pytest.raises(FieldError, match=r"d: depth must be > 0.*\[2\]"):
        REP.decode(f, CTX)
    REP.decode(f, CTX, validate=False)  # the caller vouched: no check, no error
    f = REP.encode(g, CTX)
    T = np.asarray(CTX.T_base_from_cam)
    f["n_x"][0] = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])  # closing axis along the platform normal
    with pytest.raises(DegenerateGraspError, match=r"at indices \[0\]"):
        REP.decode(f, CTX)


@pytest.mark.parametrize("n", [1, 9, 23])
def test_out_buffers_match_the_default_path(monkeypatch, n):
    """``out=`` (decode: poses and contacts; encode: the fields) fills the caller's arrays with
    exactly the default path's results, across blocks; bad buffers are typed errors."""
    monkeypatch.setattr(fused, "BLOCK", 4)
    monkeypatch.setattr(fused, "TORCH_BLOCK", 5)
    assert_codec_out_buffers(REP, random_tabletop_grasps(n, np.random.default_rng(n), CTX, frame="base"), CTX)

"""Contact-GraspNet codec: the trusted path (``validate=False``) and every evaluation form of the
fused kernel agree with the validated path and with the per-grasp reference loop."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.core import fused
from graspkit.core.errors import DegenerateGraspError
from graspkit.core.grasps import grasp_pose_errors
from graspkit.testing import (
    assert_codec_out_buffers,
    assert_codec_paths_agree,
    random_tabletop_grasps,
    tabletop_context,
)
from graspkit_contact_graspnet import ContactGraspNetRepresentation
from graspkit_contact_graspnet.reference import decode_reference, encode_reference

REP = ContactGraspNetRepresentation()
CTX = tabletop_context()


@pytest.mark.parametrize("n", [1, 7, 23])
@pytest.mark.parametrize("frame", ["camera", "base"])
def test_paths_agree_across_blocks(monkeypatch, n, frame):
    monkeypatch.setattr(fused, "BLOCK", 5)
    monkeypatch.setattr(fused, "TORCH_BLOCK", 4)
    assert_codec_paths_agree(REP, random_tabletop_grasps(n, np.random.default_rng(n), CTX, frame=frame), CTX)


def test_blocked_matches_reference_loop(monkeypatch):
    monkeypatch.setattr(fused, "BLOCK", 6)
    g = random_tabletop_grasps(40, np.random.default_rng(1), CTX, frame="camera")
    f = REP.encode(g, CTX, validate=False)
    ref = encode_reference(g, CTX)
    for k in ref:
        np.testing.assert_allclose(f[k], ref[k], atol=1e-12)
    dt, dr, dw = grasp_pose_errors(REP.decode(f, CTX, validate=False), decode_reference(ref, CTX), symmetric=False)
    assert dt.max() < 1e-12 and dr.max() < 1e-9 and dw.max() == 0.0


def test_float32_fields_decode_in_float32():
    g = random_tabletop_grasps(9, np.random.default_rng(2), CTX, frame="camera")
    f32 = {k: v.astype(np.float32) for k, v in REP.encode(g, CTX).items()}
    out = REP.decode(f32, CTX, validate=False)
    assert out.poses.dtype == np.float32 and out.contacts.dtype == np.float32
    np.testing.assert_allclose(out.poses, g.poses, atol=2e-6)


def test_trusted_path_skips_checks_validated_path_keeps_them():
    g = random_tabletop_grasps(3, np.random.default_rng(3), CTX, frame="camera")
    f = REP.encode(g, CTX)
    f["n_z"][1] = f["n_x"][1]  # approach parallel to the baseline
    with pytest.raises(DegenerateGraspError, match=r"at indices \[1\]"):
        REP.decode(f, CTX)
    REP.decode(f, CTX, validate=False)  # the caller vouched: no check, no error


@pytest.mark.slow
def test_compiled_kernel_matches_eager():
    """``compile=True`` (torch.compile, inductor) gives the eager results to rounding."""
    rep = ContactGraspNetRepresentation(compile=True)
    for n in (17, 40):  # a second size reuses the dynamic-shape kernel
        g = random_tabletop_grasps(n, np.random.default_rng(n), CTX, frame="camera").torch()
        f = REP.encode(g, CTX)
        got, want = rep.decode(f, CTX, validate=False), REP.decode(f, CTX, validate=False)
        np.testing.assert_allclose(got.poses.numpy(), want.poses.numpy(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.contacts.numpy(), want.contacts.numpy(), rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [1, 9, 23])
def test_out_buffers_match_the_default_path(monkeypatch, n):
    """``out=`` (decode: poses and contacts; encode: the fields) fills the caller's arrays with
    exactly the default path's results, across blocks; bad buffers are typed errors."""
    monkeypatch.setattr(fused, "BLOCK", 4)
    monkeypatch.setattr(fused, "TORCH_BLOCK", 5)
    assert_codec_out_buffers(REP, random_tabletop_grasps(n, np.random.default_rng(n), CTX, frame="camera"), CTX)

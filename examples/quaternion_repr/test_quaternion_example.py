"""The example plugin, registered in-process (nothing installed)."""

from __future__ import annotations

import numpy as np

import graspkit
from graspkit.testing import random_tabletop_grasps, tabletop_context


def _plugin_module():
    import importlib
    import sys
    from pathlib import Path

    here = str(Path(__file__).parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    return importlib.import_module("graspkit_quaternion_example.plugin")


def test_in_process_registration_round_trip():
    mod = _plugin_module()
    reg = graspkit.get_registry()
    assert "quaternion" not in graspkit.list_representations()
    with reg.plugin(mod, name="quaternion_example"):
        assert "quaternion" in graspkit.list_representations()
        comp = reg.get("representation", "quaternion")
        assert comp.distribution == "<in-process>"
        rep = graspkit.get_representation("quaternion")
        ctx = tabletop_context()
        g = random_tabletop_grasps(200, np.random.default_rng(3), ctx, frame="camera")
        back = rep.decode(rep.encode(g, ctx), ctx)
        dt, dr, dw = graspkit.grasp_pose_errors(g, back, symmetric=False)
        assert dt.max() < 1e-12 and dr.max() < 1e-7 and dw.max() == 0
        # and it converts to/from the built-in codecs through the canonical GraspSet
        f = graspkit.convert(rep.encode(g, ctx), "quaternion", "monograsp", ctx)
        back2 = graspkit.get_representation("monograsp").decode(f, ctx)
        dt, dr, _ = graspkit.grasp_pose_errors(ctx.grasps_in(g, "base", "t"), back2, symmetric=False)
        assert dt.max() < 1e-9 and dr.max() < 1e-7
    assert "quaternion" not in graspkit.list_representations()


def test_quaternion_hand_example():
    from graspkit_quaternion_example.codec import quat_xyzw_to_rotmat, rotmat_to_quat_xyzw

    _plugin_module()
    # 90 deg about z: q = (0, 0, sin 45, cos 45)
    R = np.array([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    q = rotmat_to_quat_xyzw(R)
    np.testing.assert_allclose(q, [[0, 0, np.sqrt(0.5), np.sqrt(0.5)]], atol=1e-12)
    np.testing.assert_allclose(quat_xyzw_to_rotmat(q), R, atol=1e-12)
    # 180 deg about x (trace -1, the branch that defeats the naive formula)
    R = np.diag([1.0, -1.0, -1.0])[None]
    np.testing.assert_allclose(np.abs(rotmat_to_quat_xyzw(R)), [[1, 0, 0, 0]], atol=1e-12)


def test_renamed_monograsp_round_trip_and_roles():
    """``keypoint_depth``: MonoGraspNet's fields under other names; exact round trip, same numbers."""
    from graspkit_quaternion_example.renamed import RENAMED

    mod = _plugin_module()
    with graspkit.get_registry().plugin(mod, name="quaternion_example"):
        rep = graspkit.get_representation("keypoint_depth")
        mono = graspkit.get_representation("monograsp")
        ctx = tabletop_context()
        g = random_tabletop_grasps(100, np.random.default_rng(5), ctx, frame="base")
        ours, theirs = rep.encode(g, ctx), mono.encode(g, ctx)
        for name, mono_name in RENAMED.items():
            np.testing.assert_array_equal(ours[name], theirs[mono_name])
        dt, dr, dw = graspkit.grasp_pose_errors(g, rep.decode(ours, ctx), symmetric=False)
        assert dt.max() < 1e-12 and dr.max() < 1e-9 and dw.max() < 1e-15
        assert {f.role for f in rep.fields} == {f.role for f in mono.fields}
        assert not rep.degenerate_mask(ours, ctx).any()

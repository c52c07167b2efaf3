"""``grasps.verify_max_per_object``: at most N physics trials per object, spread evenly, the rest -1."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.data import generate as gen


@pytest.mark.parametrize(
    ("n", "k", "expected"),
    [(10, 4, [0, 3, 6, 9]), (5, 5, [0, 1, 2, 3, 4]), (5, 9, [0, 1, 2, 3, 4]), (7, 1, [0]), (0, 3, []), (3, 2, [0, 2])],
)
def test_evenly_spread_hand_worked(n, k, expected):
    assert gen.evenly_spread(n, k).tolist() == expected


def test_budget_executes_at_most_n_per_object(monkeypatch):
    calls = []

    def fake_verify(mesh, T, poses, widths, **kw):
        calls.append((len(poses), kw["seeds"]))
        return np.zeros(len(poses), dtype=np.int8)

    import graspkit.sim as sim

    monkeypatch.setattr(sim, "verify_grasps", fake_verify)

    class Obj:
        mesh = None
        T_world_from_obj = np.eye(4)
        model = None

    monkeypatch.setattr(gen, "physical_properties", lambda model: type("P", (), {"mass": 0.1})())
    from graspkit.core.grasps import GraspSet

    poses = np.tile(np.eye(4), (12, 1, 1))
    grasps = GraspSet(poses, np.full(12, 0.04), "base")
    index = np.array([0] * 8 + [1] * 4)
    free = np.ones(12, dtype=bool)
    free[[1, 9]] = False
    cfg = gen.GraspLabelConfig(verify_max_per_object=3)
    out = gen.verify_scene_grasps([Obj(), Obj()], grasps, index, free, cfg, [[], []], (0.6, 0.6), seed=100)
    # object 0: collision-free 0,2,3,4,5,6,7 -> spread picks 0, 4, 7; object 1: 8,10,11 (3 <= budget)
    assert [c[0] for c in calls] == [3, 3]
    assert calls[0][1] == [100, 104, 107] and calls[1][1] == [108, 110, 111]
    assert np.flatnonzero(out == 0).tolist() == [0, 4, 7, 8, 10, 11]
    assert (out[[1, 2, 3, 5, 6, 9]] == -1).all()
    assert gen.GraspLabelConfig().verify_max_per_object is None  # default: every grasp

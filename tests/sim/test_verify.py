"""Physics verification of grasp labels (graspkit.sim.verify)."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.data.format import NOT_EXECUTED, TRIAL_OUTCOMES
from graspkit.sim import VERIFY_TRIAL, outcome_codes, run_trials, verify_grasps
from graspkit.sim.grasp_trial import TrialOutcome
from graspkit.sim.verify import OUTCOME_CODES

from .conftest import make_box
from .test_grasp_trial import BOX, grasp_pose, top_down


def test_codes_are_the_scene_format_codes():
    """The int8 codes written to grasps.npz: TrialOutcome's declaration order, success = 0."""
    assert [o.value for o in TrialOutcome] == list(TRIAL_OUTCOMES)
    assert OUTCOME_CODES[TrialOutcome.SUCCESS] == 0 and NOT_EXECUTED == -1
    assert outcome_codes([TrialOutcome.NO_CONTACT, TrialOutcome.SUCCESS]).tolist() == [3, 0]
    assert outcome_codes([]).dtype == np.int8
    assert VERIFY_TRIAL.shake  # labels are shaken, as ACRONYM's are


def test_verify_matches_the_trials_it_runs():
    """Held, missed (nothing between the fingers) and through-the-table grasps on a 0.3 kg box,
    each code equal to the trial's own outcome with the same seeds."""
    box = make_box(BOX)
    poses = np.stack([top_down(), top_down(x=0.12), grasp_pose([0, 0, 0.012], [0, 1, 0], [1, 0, 0])])
    widths = np.array([0.05, 0.05, 0.06])
    codes = verify_grasps(box, np.eye(4), poses, widths, mass=0.3, seeds=[4, 5, 6])
    assert codes.tolist() == [0, 3, 1]  # success, no contact, collision at pre-grasp
    batch = run_trials([(box, np.eye(4), 0.3)], poses, widths, seeds=[4, 5, 6], config=VERIFY_TRIAL)
    assert codes.tolist() == outcome_codes(batch.outcomes).tolist()


def test_verify_is_deterministic_and_seeded_per_grasp():
    box = make_box(BOX)
    poses = np.stack([top_down(x=dx) for dx in (-0.005, 0.0, 0.005)])
    kw = {"mass": 0.3, "pose_noise_translation": 0.004, "pose_noise_rotation": 0.1}
    a = verify_grasps(box, np.eye(4), poses, np.full(3, 0.05), seeds=10, **kw)
    b = verify_grasps(box, np.eye(4), poses[1:], np.full(2, 0.05), seeds=[11, 12], **kw)
    assert a[1:].tolist() == b.tolist()  # a grasp's outcome depends on its own seed only


def test_heavy_object_slips_where_a_light_one_holds():
    """Gripped off-centre by 4 cm along its length, a 4 kg box turns out of the pads (gravity torque
    4 kg x 9.81 x 0.04 m = 1.6 N m > the pads' torsional friction 2 x 0.005 m x 40 N = 0.4 N m);
    0.2 kg (0.08 N m) is held."""
    long_box = make_box((0.2, 0.05, 0.04))
    pose = grasp_pose([0.04, 0.0, 0.02], [0, 1, 0], [0, 0, -1])[None]
    light = verify_grasps(long_box, np.eye(4), pose, [0.05], mass=0.2)
    heavy = verify_grasps(long_box, np.eye(4), pose, [0.05], mass=4.0)
    assert light.tolist() == [0]
    assert heavy.tolist()[0] in (OUTCOME_CODES[TrialOutcome.SLIPPED_LIFT], OUTCOME_CODES[TrialOutcome.SLIPPED_SHAKE])


def test_no_grasps_build_nothing():
    assert verify_grasps(make_box(BOX), np.eye(4), np.zeros((0, 4, 4)), np.zeros(0)).shape == (0,)


def test_bad_width_is_a_typed_error():
    from graspkit.core.errors import WidthError

    with pytest.raises(WidthError):
        verify_grasps(make_box(BOX), np.eye(4), top_down()[None], [0.2])

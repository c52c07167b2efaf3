"""The scene format's fixed names: format name and versions, file names, the split / style / layout
vocabularies, trial-outcome codes, the tolerances of the cross-file invariants, the folder-name
patterns (reference: :mod:`graspkit.data.format`).
"""

from __future__ import annotations

import re
from typing import Literal, get_args

from graspkit.data.objects import Split

FORMAT_NAME = "graspkit-scene"


FORMAT_VERSION = 2


SUPPORTED_VERSIONS: tuple[int, ...] = (1, 2)


TRIAL_OUTCOMES: tuple[str, ...] = (
    "success",
    "collision at pre-grasp",
    "collision on approach",
    "no contact",
    "slipped during lift",
    "slipped during shake",
    "simulation unstable",
)
"""``grasps.npz`` ``trial_outcome`` code ``k >= 0`` -> outcome (the values of
:class:`graspkit.sim.grasp_trial.TrialOutcome`, in this fixed order); ``-1`` = not executed."""


NOT_EXECUTED = -1


MANIFEST_FILE = "manifest.json"


MANIFEST_DIGEST_FILE = "manifest.digest.json"


MANIFEST_DIGEST_FORMAT = "graspkit-scene-digest"


GRASPS_FILE = "grasps.npz"


StyleSplit = Literal["seen", "unseen"]


Layout = Literal["single", "clutter"]


OBJECT_SPLITS: tuple[str, ...] = get_args(Split)


STYLE_SPLITS: tuple[str, ...] = get_args(StyleSplit)


LAYOUTS: tuple[str, ...] = get_args(Layout)


NORMAL_UNIT_TOL = 1e-3
"""Allowed ``| |n| - 1 |`` of a valid (non-zero) stored normal (float32 after normalisation)."""


KEYPOINT_POSE_ATOL = 1e-6
"""Allowed entry-wise difference between ``poses_cam[k]`` and the re-expressed scene grasp."""


KEYPOINT_WIDTH_ATOL = 1e-9


_SCENE_DIR_RE = re.compile(r"^scene_(\d{6,})$")


_TEMP_DIR_RE = re.compile(r"^\.(scene_\d{6,})\.(?:tmp|old)-\d+-[0-9a-f]+$")

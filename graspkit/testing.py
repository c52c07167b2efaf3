"""Test and benchmark utilities: reproducible random grasps and a standard camera set-up.

Like ``numpy.testing``: public, imported only by tests, benchmarks and examples.
Hypothesis strategies are in :func:`grasp_arrays` (imports hypothesis lazily).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import CodecContext


def tabletop_context(
    *,
    eye: tuple[float, float, float] = (0.0, -0.45, 0.55),
    target: tuple[float, float, float] = (0.0, 0.0, 0.0),
    width: int = 320,
    height: int = 240,
    fov_y_deg: float = 50.0,
    gripper: ParallelJawGripper | None = None,
    **kwargs: Any,
) -> CodecContext:
    """A camera above a table (base frame z up, table plane z = 0) looking at ``target``."""
    return CodecContext(
        intrinsics=CameraIntrinsics.from_fov(width, height, fov_y_deg),
        T_base_from_cam=se3.look_at(eye, target),
        gripper=gripper or ParallelJawGripper.panda(),
        **kwargs,
    )


def random_tabletop_grasps(
    n: int,
    rng: np.random.Generator,
    context: CodecContext,
    *,
    frame: str = "base",
    min_down: float = 0.05,
    min_tilt: float = 0.05,
    center_radius: float = 0.12,
) -> GraspSet:
    """``n`` random grasps on a table in front of ``context``'s camera.

    Every grasp is representable by all three built-in codecs: its contact centre lies
    within ``center_radius`` of the base origin (0.02..0.15 m above the table), it
    approaches downwards (``approach . n <= -min_down``), its closing axis is at least
    ``min_tilt`` (``1 - |x . n|``) away from the platform normal, its visible contact P1
    is in front of the camera, and widths lie in ``[0.1, 0.95] * max_width``.

    Args:
        n: number of grasps.
        rng: numpy Generator.
        context: provides the gripper, platform normal and ``T_base_from_cam``.
        frame: ``"base"`` or ``"camera"``.
    Returns:
        float64 numpy GraspSet.
    """
    g = context.gripper
    up = np.asarray(context.platform_normal, dtype=np.float64)
    out_R = []
    need = n
    while need > 0:
        m = max(2 * need, 16)
        R = se3.random_rotmat(m, rng)
        ok = (R[:, :, 2] @ up <= -min_down) & (1.0 - np.abs(R[:, :, 0] @ up) >= min_tilt)
        out_R.append(R[ok][:need])
        need -= int(min(ok.sum(), need))
    R = np.concatenate(out_R)[:n]
    c = rng.uniform(-center_radius, center_radius, size=(n, 3))
    c[:, 2] = rng.uniform(0.02, 0.15, size=n)
    widths = rng.uniform(0.1, 0.95, size=n) * g.max_width
    t = c - g.contact_depth * R[:, :, 2]
    grasps = GraspSet(
        poses=se3.pose_from_rotmat_translation(R, t),
        widths=widths,
        frame="base",
        scores=rng.uniform(size=n),
        gripper=g,
    )
    grasps = replace(grasps, contacts=grasps.contact_points())
    if frame == "camera":
        return context.grasps_in(grasps, "camera", "random_tabletop_grasps")
    return grasps


def tabletop_grasp_sets(n_max: int = 8, frame: str = "base"):
    """Hypothesis strategy of float64 GraspSets (1..``n_max`` grasps, in ``frame``) drawn by
    :func:`random_tabletop_grasps` for :func:`tabletop_context` from a shrinkable seed."""
    from hypothesis import strategies as st

    ctx = tabletop_context()

    def build(args):
        seed, n = args
        return random_tabletop_grasps(n, np.random.default_rng(seed), ctx, frame=frame)

    return st.tuples(st.integers(0, 2**32 - 1), st.integers(1, n_max)).map(build)

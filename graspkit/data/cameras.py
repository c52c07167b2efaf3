"""Camera trajectories on a hemisphere around the table, like a robot arm's capture sequence.

Conventions: world = base frame (z up, table top at z = 0); poses are OpenCV
``T_world_from_cam`` (x right, y down, z forward), built with :func:`graspkit.core.se3.look_at`.
Angles in degrees at this configuration boundary (documented per argument), metres otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from graspkit.core import se3
from graspkit.core.errors import ConfigError


def hemisphere_trajectory(
    n_views: int,
    rng: np.random.Generator,
    *,
    target: Sequence[float] = (0.0, 0.0, 0.04),
    radius: tuple[float, float] = (0.45, 0.6),
    elevation_deg: tuple[float, float] = (35.0, 70.0),
    azimuth_span_deg: float = 120.0,
    target_jitter: float = 0.02,
) -> np.ndarray:
    """``(n_views, 4, 4)`` camera poses sweeping an arc of the hemisphere around ``target``.

    The azimuth starts at a uniformly random angle and advances evenly over
    ``azimuth_span_deg`` (an arm sweeping around the table); elevation (above the table
    plane) and distance are drawn per view in the given ranges; each camera looks at
    ``target`` plus uniform jitter of ``+-target_jitter`` m per axis.

    Args:
        n_views: number of views (>= 1).
        rng: numpy Generator (the only randomness).
        target: world point the cameras look at, metres.
        radius: ``(min, max)`` camera distance to the target, metres.
        elevation_deg: ``(min, max)`` elevation above the table plane, degrees, in (0, 90).
        azimuth_span_deg: arc covered by the sweep, degrees.
        target_jitter: look-at jitter, metres.
    """
    if n_views < 1:
        raise ConfigError(f"n_views: expected >= 1, got {n_views}")
    lo, hi = elevation_deg
    if not (0.0 < lo <= hi < 90.0):
        raise ConfigError(f"elevation_deg: expected 0 < min <= max < 90, got {elevation_deg}")
    if not (0.0 < radius[0] <= radius[1]):
        raise ConfigError(f"radius: expected 0 < min <= max, got {radius}")
    az0 = rng.uniform(0.0, 2 * np.pi)
    steps = np.linspace(0.0, np.deg2rad(azimuth_span_deg), n_views, endpoint=n_views > 1)
    az = az0 + steps
    el = np.deg2rad(rng.uniform(lo, hi, size=n_views))
    r = rng.uniform(radius[0], radius[1], size=n_views)
    tgt = np.asarray(target, dtype=np.float64) + rng.uniform(-target_jitter, target_jitter, size=(n_views, 3))
    eye = tgt + r[:, None] * np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    return np.stack([se3.look_at(e, t) for e, t in zip(eye, tgt, strict=True)])

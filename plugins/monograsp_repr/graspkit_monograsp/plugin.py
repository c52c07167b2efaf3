"""Entry point of the ``graspkit-monograsp`` distribution (``graspkit`` group)."""

from __future__ import annotations

from collections.abc import Callable, Mapping

from graspkit import hookimpl
from graspkit_monograsp.codec import MonoGraspRepresentation


@hookimpl
def graspkit_representations() -> Mapping[str, Callable[..., MonoGraspRepresentation]]:
    """``monograsp``: MonoGraspNet {n_x, p, d, w, phi} (options: ``min_sin``, ``approach_tol``)."""
    return {"monograsp": MonoGraspRepresentation}

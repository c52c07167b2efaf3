"""graspkit entry point of the L2G plugin (``[project.entry-points.graspkit] l2g = "graspkit_l2g.plugin"``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from graspkit import hookimpl
from graspkit_l2g.codec import L2GRepresentation


@hookimpl
def graspkit_representations() -> Mapping[str, Callable[..., Any]]:
    """Registers :class:`~graspkit_l2g.codec.L2GRepresentation` as ``"l2g"``."""
    return {"l2g": L2GRepresentation}

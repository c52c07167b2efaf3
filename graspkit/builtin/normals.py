"""Built-in normal sources (slot ``normal_source``), registered through the ``graspkit_normal_sources`` hook.

* ``learned``: :class:`~graspkit.components.normals.LearnedNormalSource` (Bae-style, with kappa);
* ``from_depth``: :class:`~graspkit.components.normals.FromDepthNormalSource` (depth + intrinsics);
* ``oracle``: :class:`~graspkit.components.normals.OracleNormalSource` (ground truth from the batch);
* ``none``: :class:`~graspkit.components.normals.NoNormalSource` (the "w/o normal" ablation).
"""

from __future__ import annotations

from typing import Any

from graspkit.components.normals import (
    FromDepthNormalSource,
    LearnedNormalSource,
    NoNormalSource,
    OracleNormalSource,
)
from graspkit.registry.hookspecs import hookimpl


@hookimpl
def graspkit_normal_sources() -> dict[str, Any]:
    return {
        "learned": LearnedNormalSource,
        "from_depth": FromDepthNormalSource,
        "oracle": OracleNormalSource,
        "none": NoNormalSource,
    }

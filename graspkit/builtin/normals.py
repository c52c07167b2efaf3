"""Built-in normal sources (slot ``normal_source``), registered through the ``graspkit_normal_sources`` hook.

* ``learned``: :class:`~graspkit.components.normals.LearnedNormalSource` (Bae-style, with kappa);
* ``from_depth``: :class:`~graspkit.components.normals.FromDepthNormalSource` (depth + intrinsics);
* ``oracle``: :class:`~graspkit.components.normals.OracleNormalSource` (ground truth from the batch);
* ``none``: :class:`~graspkit.components.normals.NoNormalSource` (the "w/o normal" ablation).
"""

from __future__ import annotations

from typing import Any

from graspkit.registry.hookspecs import hookimpl
from graspkit.registry.lazy import lazy_table

_MODULE = "graspkit.components.normals"


@hookimpl
def graspkit_normal_sources() -> dict[str, Any]:
    return lazy_table(
        "normal_source",
        {
            "learned": f"{_MODULE}:LearnedNormalSource",
            "from_depth": f"{_MODULE}:FromDepthNormalSource",
            "oracle": f"{_MODULE}:OracleNormalSource",
            "none": f"{_MODULE}:NoNormalSource",
        },
        {
            "learned": "Bae-style normal network with concentration kappa",
            "from_depth": "normals from a depth map and the intrinsics",
            "oracle": "ground-truth normals from the batch",
            "none": "no normals (the 'w/o normal' ablation)",
        },
    )

"""Built-in keypoint detectors: ``heatmap`` (CenterNet/GKNet-style) and ``oracle`` (ground truth).

Registered through the same ``graspkit_detectors`` hook third-party plugins use. Factory
keyword options (all JSON-able) are the constructor arguments of the classes, e.g.
``heatmap: backbone="resnet18", stride=4``; ``oracle`` takes none.
"""

from __future__ import annotations

from typing import Any

from graspkit.registry.hookspecs import hookimpl
from graspkit.registry.lazy import lazy_table


@hookimpl
def graspkit_detectors() -> dict[str, Any]:
    # lazy: building the tables never imports torch (the module loads when a detector is built)
    return lazy_table(
        "detector",
        {
            "heatmap": "graspkit.components.detectors:HeatmapDetector",
            "oracle": "graspkit.components.detectors:OracleDetector",
        },
        {"heatmap": "CenterNet/GKNet-style keypoint heatmap network", "oracle": "ground-truth keypoints (score 1)"},
    )

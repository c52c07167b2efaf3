"""Built-in keypoint detectors: ``heatmap`` (CenterNet/GKNet-style) and ``oracle`` (ground truth).

Registered through the same ``graspkit_detectors`` hook third-party plugins use. Factory
keyword options (all JSON-able) are the constructor arguments of the classes, e.g.
``heatmap: backbone="resnet18", stride=4``; ``oracle`` takes none.
"""

from __future__ import annotations

from typing import Any

from graspkit.registry.hookspecs import hookimpl


@hookimpl
def graspkit_detectors() -> dict[str, Any]:
    # Imported when the tables are built, not when the plugin module is imported (torch is heavy).
    from graspkit.components.detectors import HeatmapDetector, OracleDetector

    return {"heatmap": HeatmapDetector, "oracle": OracleDetector}

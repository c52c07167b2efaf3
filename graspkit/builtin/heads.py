"""Built-in per-keypoint heads (slot ``head``), registered through the ``graspkit_heads`` hook.

* ``dwa``: :class:`~graspkit.components.heads.DWAHead` (MonoGraspNet's depth / width / angle
  network). Its ``fields`` and ``max_width`` come from the pipeline at build time (the
  representation's fields minus the provided ones, the gripper's maximum opening); the other
  keyword arguments come from the config.
* ``dense``: :class:`~graspkit.components.dense.DenseFieldHead` (one encoder-decoder pass, per-pixel
  field maps read at the keypoints, depth relative to the known table plane).
"""

from __future__ import annotations

from typing import Any

from graspkit.registry.hookspecs import hookimpl
from graspkit.registry.lazy import lazy_table


@hookimpl
def graspkit_heads() -> dict[str, Any]:
    return lazy_table(
        "head",
        {"dwa": "graspkit.components.heads:DWAHead", "dense": "graspkit.components.dense:DenseFieldHead"},
        {
            "dwa": "MonoGraspNet's per-keypoint depth / width / angle regression from crops",
            "dense": "per-pixel field maps from one image pass, read at the keypoints; depth relative to the table",
        },
    )

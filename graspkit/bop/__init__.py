"""Real captures in the BOP format (bop_toolkit layout): import into graspkit scenes, export to BOP.

* :mod:`graspkit.bop.reader` — the BOP layout, checked (:class:`BopFormatError` names file and key).
* :mod:`graspkit.bop.plane` — the support plane (RANSAC on capture depth, or under the objects) and
  the base frame ``T_base_from_cam`` with ``z`` along its normal.
* :mod:`graspkit.bop.importer` — ``graspkit import-bop``: each image -> a one-view scene with GT
  geometry from the renderer's geometry pass, labels from the generator's labeller, visible keypoints.
* :mod:`graspkit.bop.exporter` — ``graspkit export-bop``: graspkit scenes -> a BOP dataset.
"""

from graspkit.bop.exporter import ExportBopConfig, export_bop, export_scene
from graspkit.bop.importer import ImportBopConfig, PlaneConfig, graspkit_scene_id, import_bop, import_image
from graspkit.bop.plane import Plane, PlaneEstimateError, base_from_plane, plane_from_objects, ransac_plane
from graspkit.bop.reader import BopFormatError, BopImage, BopMissingModelError, read_bop_split

__all__ = [
    "BopFormatError",
    "BopImage",
    "BopMissingModelError",
    "ExportBopConfig",
    "ImportBopConfig",
    "Plane",
    "PlaneConfig",
    "PlaneEstimateError",
    "base_from_plane",
    "export_bop",
    "export_scene",
    "graspkit_scene_id",
    "import_bop",
    "import_image",
    "plane_from_objects",
    "ransac_plane",
    "read_bop_split",
]

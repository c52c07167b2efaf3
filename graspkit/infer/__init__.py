"""Inference outputs: ``graspkit infer`` (:mod:`graspkit.infer.app`) and what it writes.

* :mod:`graspkit.infer.exports`: grasp files (graspkit npz / JSON, GraspNet-1Billion ``(N, 17)``,
  ACRONYM-style transforms) and their readers;
* :mod:`graspkit.infer.overlay`: the 2D overlay PNG;
* :mod:`graspkit.infer.scene3d`: the 3D scene GLB;
* :mod:`graspkit.infer.timing`: per-stage latency of :meth:`GraspPipeline.predict`;
* :mod:`graspkit.infer.app`: inputs, the batch function API (:func:`~graspkit.infer.app.infer`) and
  the Hydra task :func:`~graspkit.infer.app.infer_task`.

Only the exporters (numpy) are imported here; import the other modules by name (they pull in
PIL, trimesh and torch).
"""

from graspkit.infer.exports import (
    ExportFormatError,
    from_acronym_arrays,
    from_graspnet_array,
    load_acronym,
    load_graspnet,
    load_grasps_json,
    load_grasps_npz,
    save_acronym,
    save_graspnet,
    save_grasps_json,
    save_grasps_npz,
    to_acronym_arrays,
    to_graspnet_array,
)

__all__ = [
    "ExportFormatError",
    "from_acronym_arrays",
    "from_graspnet_array",
    "load_acronym",
    "load_graspnet",
    "load_grasps_json",
    "load_grasps_npz",
    "save_acronym",
    "save_graspnet",
    "save_grasps_json",
    "save_grasps_npz",
    "to_acronym_arrays",
    "to_graspnet_array",
]

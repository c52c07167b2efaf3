"""graspkit's math core: SE(3), camera, gripper, GraspSet, the Representation protocol.

Imports numpy, pydantic and (optionally, as an array backend) torch. Never imports
torch.nn, datasets, Hydra or the plugin registry, and does no IO.
"""

from graspkit.core import se3
from graspkit.core.arrays import Array
from graspkit.core.arrays import namespace as array_namespace
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.grasps import GraspSet, grasp_pose_errors
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import (
    BaseRepresentation,
    CodecContext,
    Fields,
    FieldSpec,
    Representation,
    convert,
)

__all__ = [
    "Array",
    "BaseRepresentation",
    "CameraIntrinsics",
    "CodecContext",
    "FieldSpec",
    "Fields",
    "GraspSet",
    "ParallelJawGripper",
    "Representation",
    "array_namespace",
    "convert",
    "grasp_pose_errors",
    "se3",
]

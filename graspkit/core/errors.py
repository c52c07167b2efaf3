"""Typed errors raised by graspkit.

Every error is a :class:`GraspkitError`; the input-validation ones also subclass
:class:`ValueError` so callers that already catch ``ValueError`` keep working.
Messages always say *what* was wrong and *where* (argument name, field name,
offending indices).
"""

from __future__ import annotations


class GraspkitError(Exception):
    """Base class of every error graspkit raises on purpose."""


class ParameterError(GraspkitError, ValueError):
    """A parameter or input object is unusable: a value out of range, an unknown option, or an
    object of the wrong kind. Base of the layers' specific parameter errors (e.g.
    ``graspkit.sim.errors.SimParameterError``, ``graspkit.data.labels.LabelError``), so one
    ``except ParameterError`` catches them all."""


class ShapeError(GraspkitError, ValueError):
    """An array has the wrong number of dimensions or the wrong trailing shape."""


class NonFiniteError(GraspkitError, ValueError):
    """An array contains NaN or +-inf where finite numbers are required."""


class NotARotationError(GraspkitError, ValueError):
    """A 3x3 block is not a proper rotation (not orthonormal, or det != +1)."""


class WidthError(GraspkitError, ValueError):
    """A gripper opening width is negative or above the gripper's maximum."""


class FrameError(GraspkitError, ValueError):
    """Poses are in a frame the operation cannot use, or a transform is missing."""


class ContextError(GraspkitError, ValueError):
    """A codec needs something (intrinsics, camera pose, ...) the context lacks."""


class FieldError(GraspkitError, ValueError):
    """A representation's field dictionary is missing a field or has a bad one."""


class UnrepresentableGraspError(GraspkitError, ValueError):
    """A grasp cannot be written in a representation (e.g. it approaches upwards)."""


class DegenerateGraspError(GraspkitError, ValueError):
    """Fields that do not determine a unique pose (e.g. closing axis parallel to the
    platform normal in the MonoGraspNet recovery)."""


class InfeasibleAngleError(GraspkitError, ValueError):
    """A predicted angle outside the feasible range, with ``angle_policy='raise'``."""


class PluginError(GraspkitError):
    """Base class of plugin-registry errors."""


class DuplicateComponentError(PluginError):
    """Two plugins registered the same name in the same slot."""


class PluginLoadError(PluginError):
    """A plugin (entry point) failed to import or to register its components."""


class UnknownComponentError(PluginError, KeyError):
    """A component name that no plugin registered; the message lists the valid ones."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class ConfigError(ParameterError):
    """A composed configuration, or a configuration argument of a component, failed validation."""


class InputTypeError(ParameterError, TypeError):
    """An argument of the wrong Python type (a string, complex or bool array where real numbers
    belong, a dict where a GraspSet or CameraIntrinsics belongs, ``None`` where a gripper belongs).
    Also a :class:`TypeError`."""


class CameraModelError(ParameterError):
    """Camera intrinsics that describe no usable pinhole camera: non-finite values, a field of view
    outside ``(MIN_FOV_DEG, MAX_FOV_DEG)``, a principal point outside the image, or points
    projected from behind the camera."""


class OutputPathError(ParameterError):
    """An output location that cannot take the outputs (not a directory, not creatable, not
    writable), found before any work starts."""


def format_indices(mask_or_indices, limit: int = 10) -> str:
    """Render the first ``limit`` offending indices of a boolean mask or index list."""
    import numpy as np

    arr = np.asarray(mask_or_indices)
    idx = np.flatnonzero(arr) if arr.dtype == bool else arr.reshape(-1)
    shown = ", ".join(str(int(i)) for i in idx[:limit])
    more = f", ... ({idx.size} in all)" if idx.size > limit else ""
    return f"[{shown}{more}]"


class MissingDependencyError(GraspkitError, ImportError):
    """A component needs an optional dependency that is not importable (e.g. torch for the
    networks); the message names the component and the missing module."""

"""The errors of the scene format (every one a :class:`~graspkit.core.errors.GraspkitError`)."""

from __future__ import annotations

from graspkit.core.errors import GraspkitError


class SceneFormatError(GraspkitError, ValueError):
    """A scene on disk (or about to be written) breaks the format: a missing or unreadable file,
    invalid JSON, a manifest validation error, an unknown format version, a checksum mismatch, an
    array of the wrong shape or dtype, or arrays inconsistent with each other. The message names
    the file and the array or manifest key."""


class SceneExistsError(GraspkitError, FileExistsError):
    """:func:`write_scene` was asked to write a scene id whose folder already exists."""


class ViewIndexError(GraspkitError, IndexError):
    """A view index that the scene does not have (also an :class:`IndexError`)."""

"""Typed errors of the simulation layer.

They subclass :class:`graspkit.core.errors.GraspkitError` (and ``ValueError`` for the
input-validation ones), like every error graspkit raises on purpose. They live here until
they are moved into :mod:`graspkit.core.errors`.
"""

from __future__ import annotations

from graspkit.core.errors import GraspkitError


class MeshError(GraspkitError, ValueError):
    """A mesh is unusable for simulation: not a ``trimesh.Trimesh``, empty, non-finite,
    or of zero volume (flat or degenerate), or its convex decomposition came out empty."""


class SimParameterError(GraspkitError, ValueError):
    """A simulation parameter is out of range (non-positive size, mass, time, friction, ...),
    names an unknown option (mode, method), or does not fit the other arguments."""


class PlacementError(GraspkitError, ValueError):
    """Objects cannot be laid out without initial overlap in the requested region."""


class SettleError(GraspkitError, RuntimeError):
    """Objects did not come to rest on the table (fell off, kept moving, or the simulation
    went unstable) in any of the allowed attempts. The message lists each attempt's reason."""

"""Typed errors of the simulation layer.

The input-validation ones subclass :class:`graspkit.core.errors.ParameterError` (a
:class:`~graspkit.core.errors.GraspkitError` and a ``ValueError``); :class:`SettleError` is a
``RuntimeError``: the inputs were fine, the simulation did not come to rest.
"""

from __future__ import annotations

from graspkit.core.errors import GraspkitError, ParameterError


class MeshError(ParameterError):
    """A mesh is unusable for simulation: not a ``trimesh.Trimesh``, empty, non-finite,
    or of zero volume (flat or degenerate), or its convex decomposition came out empty."""


class SimParameterError(ParameterError):
    """A simulation parameter is out of range (non-positive size, mass, time, friction, ...),
    names an unknown option (mode, method), or does not fit the other arguments."""


class PlacementError(ParameterError):
    """Objects cannot be laid out without initial overlap in the requested region."""


class SettleError(GraspkitError, RuntimeError):
    """Objects did not come to rest on the table (fell off, kept moving, or the simulation
    went unstable) in any of the allowed attempts. The message lists each attempt's reason."""

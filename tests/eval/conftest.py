"""Shared fixtures of the evaluation tests."""

from __future__ import annotations

import pytest

import graspkit.builtin.methods as builtin_methods
from graspkit.registry import get_registry


@pytest.fixture(scope="module")
def methods_registered():
    """The built-in methods in the process-wide registry (in-process, unless already built in)."""
    reg = get_registry()
    if "oracle" in reg.names("method"):
        yield
        return
    with reg.plugin(builtin_methods, "graspkit.builtin.methods"):
        yield

"""Lazy component factories: a slot's table lists a component without importing its module.

graspkit's torch-backed built-ins (detectors, normal sources, heads) are registered as
:class:`LazyFactory` objects, so building the registry's tables — and with it ``import graspkit``,
listing and using the numpy math core and the codecs — never imports torch. The component's
module is imported when the component is first built or inspected; a missing dependency is then a
:class:`~graspkit.core.errors.MissingDependencyError` naming the slot, the component and the module.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

from graspkit.core.errors import MissingDependencyError


class LazyFactory:
    """A factory given as ``"package.module:attribute"``, imported on first use.

    Calling it builds the component (``factory(**options)``); ``inspect.signature`` and ``__doc__``
    resolve to the target's, so the config store and ``graspkit plugins`` see the real options.

    Args:
        target: ``"module:attribute"`` of the real factory (usually a class).
        slot: the plugin slot, for error messages.
        name: the component's registered name, for error messages.
        summary: one line shown by ``graspkit plugins`` without importing the target.
    """

    __slots__ = ("_loaded", "name", "slot", "summary", "target")

    def __init__(self, target: str, *, slot: str, name: str, summary: str = "") -> None:
        if target.count(":") != 1:
            raise ValueError(f"LazyFactory target: expected 'module:attribute', got {target!r}")
        self.target = target
        self.slot = slot
        self.name = name
        self.summary = summary
        self._loaded: Any = None

    def load(self) -> Any:
        """The real factory (imports its module once)."""
        if self._loaded is None:
            module, attr = self.target.split(":")
            try:
                self._loaded = getattr(importlib.import_module(module), attr)
            except ImportError as exc:
                raise MissingDependencyError(
                    f"{self.slot} {self.name!r} ({self.target}) cannot be loaded: {exc}. "
                    f"This component needs the optional dependencies of graspkit's torch layer "
                    f"(torch, torchvision, timm); the numpy math core and the codecs work without them."
                ) from exc
        return self._loaded

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.load()(*args, **kwargs)

    @property
    def __signature__(self) -> inspect.Signature:
        return inspect.signature(self.load())

    @property
    def __doc__(self) -> str:  # type: ignore[override]
        try:
            return self.load().__doc__ or self.summary
        except MissingDependencyError:
            return self.summary or f"(needs torch) {self.target}"

    def __repr__(self) -> str:
        return f"LazyFactory({self.target!r}, slot={self.slot!r}, name={self.name!r})"


def lazy_table(slot: str, targets: dict[str, str], summaries: dict[str, str] | None = None) -> dict[str, LazyFactory]:
    """``name -> LazyFactory`` for a hook implementation (``targets``: ``name -> "module:attr"``)."""
    summaries = summaries or {}
    return {name: LazyFactory(t, slot=slot, name=name, summary=summaries.get(name, "")) for name, t in targets.items()}


__all__ = ["LazyFactory", "lazy_table"]

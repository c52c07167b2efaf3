"""One progress-bar rule for every long loop (tqdm, imported only when a bar is shown)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def progress(
    iterable: Iterable[Any] | None = None,
    *,
    enabled: bool = True,
    desc: str = "",
    total: int | None = None,
    initial: int = 0,
    unit: str = "it",
    leave: bool = True,
) -> Any:
    """A tqdm bar over ``iterable`` (or a manual bar of ``total`` steps when ``iterable`` is None)
    when ``enabled``; otherwise ``iterable`` itself (``None`` for a manual bar), so callers iterate
    or call ``bar.update(k)`` / ``bar.close()`` only where a bar exists."""
    if not enabled:
        return iterable
    from tqdm.auto import tqdm

    return tqdm(iterable, desc=desc, total=total, initial=initial, unit=unit, leave=leave, dynamic_ncols=True)


__all__ = ["progress"]

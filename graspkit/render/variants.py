"""Which Mitsuba variant renders: ``auto`` = the LLVM JIT variant where it works, else ``scalar_rgb``.

Mitsuba's ``llvm_ad_rgb`` renders a 320x240 glass+metal frame about 2.5x faster than
``scalar_rgb`` (measured: 0.18 s vs 0.45 s per 16-spp frame after the first JIT run), but needs the LLVM runtime
(``libLLVM``, e.g. ``apt-get install libllvm19``; ``bash dev.sh setup`` installs it where it can)
and aborts the whole process on some machines. So ``auto`` is resolved by a **probe in a child
process** (import Mitsuba, set the variant, render a 4x4 frame) whose crash cannot take the caller
down; the answer is cached per process. Where the probe fails, ``auto`` falls back to
``scalar_rgb`` with a :class:`RuntimeWarning` that says how to get the fast variant.

The environment variable ``GRASPKIT_RENDER_VARIANT`` overrides what ``auto`` means (e.g.
``scalar_rgb`` for bit-stable CPU renders). The geometry (depth, normals, instances, sensor depth)
is the same for both variants to 1e-6 m; the path-traced RGB differs in its noise, so a dataset
records the resolved name, never ``auto``.
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import warnings

from graspkit.core.errors import ConfigError

__all__ = ["AUTO", "FALLBACK_VARIANT", "FAST_VARIANT", "fast_variant_works", "resolve_variant"]

AUTO = "auto"
FAST_VARIANT = "llvm_ad_rgb"
FALLBACK_VARIANT = "scalar_rgb"
ENV = "GRASPKIT_RENDER_VARIANT"

_PROBE = """
import mitsuba as mi
mi.set_variant({variant!r})
scene = mi.load_dict({{"type": "scene", "integrator": {{"type": "path"}},
    "sensor": {{"type": "perspective", "film": {{"type": "hdrfilm", "width": 4, "height": 4}}}},
    "shape": {{"type": "sphere", "center": [0, 0, 3]}}, "light": {{"type": "constant"}}}})
image = mi.render(scene, spp=1)
assert image.shape[0] == 4
"""


@functools.cache
def fast_variant_works(variant: str = FAST_VARIANT, timeout: float = 120.0) -> bool:
    """True when ``variant`` imports, is set and renders a 4x4 frame in a child process."""
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE.format(variant=variant)], capture_output=True,
                             timeout=timeout, check=False)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired):
        return False
    return res.returncode == 0


def resolve_variant(variant: str) -> str:
    """``variant`` itself, or for ``"auto"`` the variant to render with (module docstring).

    Raises:
        ConfigError: ``variant`` is not a string, or ``GRASPKIT_RENDER_VARIANT`` is ``auto``.
    """
    if not isinstance(variant, str) or not variant:
        raise ConfigError(f"render.variant: expected a Mitsuba variant name or 'auto', got {variant!r}")
    if variant != AUTO:
        return variant
    forced = os.environ.get(ENV)
    if forced:
        if forced == AUTO:
            raise ConfigError(f"{ENV}=auto: name a variant (e.g. {FAST_VARIANT} or {FALLBACK_VARIANT})")
        return forced
    if fast_variant_works():
        return FAST_VARIANT
    warnings.warn(
        f"render.variant=auto: Mitsuba's {FAST_VARIANT} does not run here (no LLVM runtime? `apt-get install "
        f"libllvm19`, or `bash dev.sh setup` as root); rendering with {FALLBACK_VARIANT}, about 2.5x slower",
        RuntimeWarning,
        stacklevel=2,
    )
    return FALLBACK_VARIANT

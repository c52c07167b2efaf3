"""render.variant=auto: the LLVM variant where a child-process probe renders, else scalar_rgb with a
warning; explicit names pass through; datasets record the resolved name."""

from __future__ import annotations

import warnings

import pytest

from graspkit.core.errors import ConfigError
from graspkit.data.generate import RenderConfig
from graspkit.render import variants


def test_explicit_variants_pass_through_and_auto_resolves(monkeypatch):
    monkeypatch.delenv(variants.ENV, raising=False)
    assert variants.resolve_variant("scalar_rgb") == "scalar_rgb"
    want = variants.FAST_VARIANT if variants.fast_variant_works() else variants.FALLBACK_VARIANT
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert variants.resolve_variant("auto") == want
    assert any(w.category is RuntimeWarning for w in caught) == (want == variants.FALLBACK_VARIANT)
    assert RenderConfig().variant in (variants.FAST_VARIANT, variants.FALLBACK_VARIANT)  # never "auto"
    monkeypatch.setenv(variants.ENV, "scalar_rgb")
    assert RenderConfig(variant="auto").variant == "scalar_rgb"
    monkeypatch.setenv(variants.ENV, "auto")
    with pytest.raises(ConfigError, match="name a variant"):
        variants.resolve_variant("auto")
    with pytest.raises(ConfigError, match=r"render\.variant"):
        variants.resolve_variant("")


def test_a_variant_that_cannot_run_falls_back_with_a_warning(monkeypatch):
    """The probe runs in a child process: a variant Mitsuba does not have fails there, not here."""
    monkeypatch.delenv(variants.ENV, raising=False)
    assert variants.fast_variant_works("no_such_variant_rgb") is False
    monkeypatch.setattr(variants, "fast_variant_works", lambda: False)
    with pytest.warns(RuntimeWarning, match="libllvm19"):
        assert variants.resolve_variant("auto") == "scalar_rgb"

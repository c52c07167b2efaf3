"""Backbones: timm feature extractors, built through the ``backbone`` plugin slot.

Every component that takes a backbone (the heatmap detector, the learned normal source, the DWA
head, the monocular depth baseline) resolves its name with :func:`build_backbone`, so a backbone a
third party registers in the ``backbone`` slot works everywhere. Names not registered are taken as
timm model names. No weights are ever downloaded (``pretrained=False``).
"""

from __future__ import annotations

from typing import Any

from graspkit.core.errors import ConfigError


def create_timm_backbone(model_name: str, in_chans: int = 3, **kwargs: Any) -> Any:
    """A timm model without classifier (``num_classes=0``), ``pretrained=False``.

    Args:
        model_name: any ``timm.list_models()`` name.
        in_chans: input channels (6 for the DWA head: RGB crop || normal crop).
        **kwargs: passed to ``timm.create_model`` (e.g. ``img_size``, ``patch_size``,
            ``features_only=True`` for a multi-scale feature extractor with ``feature_info``).
    Returns:
        ``torch.nn.Module`` mapping ``(B, in_chans, H, W)`` to pooled features ``(B, C)``
        (``module.num_features`` is ``C``), or with ``features_only=True`` to a list of feature
        maps described by ``module.feature_info``.
    """
    import timm

    return timm.create_model(model_name, pretrained=False, num_classes=0, in_chans=in_chans, **kwargs)


def build_backbone(name: str, *, in_chans: int = 3, features_only: bool = False, **kwargs: Any) -> Any:
    """The backbone called ``name``: a registered ``backbone`` component, else a timm model.

    Args:
        name: a name registered in the ``backbone`` slot (``graspkit plugins`` lists them) or any
            timm model name.
        in_chans: input channels.
        features_only: a multi-scale feature extractor (timm ``features_only``, with
            ``feature_info``) instead of a pooled-feature model.
        **kwargs: further factory / ``timm.create_model`` options.
    Raises:
        ConfigError: naming the backbone when neither the registry nor timm can build it.
    """
    from graspkit.registry import get_registry

    reg = get_registry()
    if features_only:
        kwargs = {**kwargs, "features_only": True}
    try:
        if name in reg.names("backbone"):
            return reg.create("backbone", name, in_chans=in_chans, **kwargs)
        return create_timm_backbone(name, in_chans=in_chans, **kwargs)
    except ConfigError:
        raise
    except Exception as exc:  # timm raises RuntimeError for unknown names, TypeError for bad options
        what = "registered backbone" if name in reg.names("backbone") else "timm model"
        raise ConfigError(
            f"backbone: cannot build {what} {name!r} (in_chans={in_chans}, {kwargs}): {type(exc).__name__}: {exc}"
        ) from exc


__all__ = ["build_backbone", "create_timm_backbone"]

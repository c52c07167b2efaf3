"""Built-in backbones: timm models, randomly initialised (no weights are downloaded).

Each registered name is a preset of :func:`create_timm_backbone`; any other timm model
can be used through the ``timm`` entry with ``model_name=...``.
"""

from __future__ import annotations

from functools import partial
from typing import Any

from graspkit.registry.hookspecs import hookimpl


def create_timm_backbone(model_name: str, in_chans: int = 3, **kwargs: Any) -> Any:
    """A timm model without classifier (``num_classes=0``), ``pretrained=False``.

    Args:
        model_name: any ``timm.list_models()`` name.
        in_chans: input channels (6 for the DWA head: RGB crop || normal crop).
        **kwargs: passed to ``timm.create_model`` (e.g. ``img_size``, ``patch_size``).
    Returns:
        ``torch.nn.Module`` mapping ``(B, in_chans, H, W)`` to pooled features ``(B, C)``;
        ``module.num_features`` is ``C``.
    """
    import timm

    return timm.create_model(model_name, pretrained=False, num_classes=0, in_chans=in_chans, **kwargs)


PRESETS: dict[str, dict[str, Any]] = {
    "resnet18": {"model_name": "resnet18"},
    "resnet34": {"model_name": "resnet34"},
    "dla34": {"model_name": "dla34"},
    "convnext_atto": {"model_name": "convnext_atto"},
    "mobilenetv3_small": {"model_name": "mobilenetv3_small_100"},
    # The paper's DWA backbone: Swin-B on 112x112 inputs with patch size 2
    # (56x56 tokens, window 7 -> 7x7x1024 features at stage 4).
    "swin_base_paper": {"model_name": "swin_base_patch4_window7_224", "img_size": 112, "patch_size": 2},
}


@hookimpl
def graspkit_backbones() -> dict[str, Any]:
    table: dict[str, Any] = {"timm": create_timm_backbone}
    for name, preset in PRESETS.items():
        factory = partial(_preset, preset)
        extra = ", ".join(f"{k}={v}" for k, v in preset.items() if k != "model_name") or "defaults"
        factory.__doc__ = f"timm {preset['model_name']} ({extra})"
        table[name] = factory
    return table


def _preset(preset: dict[str, Any], **overrides: Any) -> Any:
    return create_timm_backbone(**{**preset, **overrides})

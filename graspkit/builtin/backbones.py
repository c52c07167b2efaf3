"""Built-in backbones: timm models, randomly initialised (no weights are downloaded).

Each registered name is a preset of :func:`graspkit.components.backbones.create_timm_backbone`;
any other timm model can be used through the ``timm`` entry with ``model_name=...``. A backbone
factory takes ``in_chans`` and timm-style options (``features_only=True`` for a multi-scale
extractor) and returns a ``torch.nn.Module``; components resolve names through this slot with
:func:`graspkit.components.backbones.build_backbone`.
"""

from __future__ import annotations

from functools import partial
from typing import Any

from graspkit.registry.hookspecs import hookimpl
from graspkit.registry.lazy import LazyFactory

_TIMM = LazyFactory(
    "graspkit.components.backbones:create_timm_backbone",
    slot="backbone",
    name="timm",
    summary="any timm model (model_name=...), randomly initialised",
)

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
    table: dict[str, Any] = {"timm": _TIMM}
    for name, preset in PRESETS.items():
        factory = partial(_preset, preset)
        extra = ", ".join(f"{k}={v}" for k, v in preset.items() if k != "model_name") or "defaults"
        factory.__doc__ = f"timm {preset['model_name']} ({extra})"
        table[name] = factory
    return table


def _preset(preset: dict[str, Any], **overrides: Any) -> Any:
    return _TIMM(**{**preset, **overrides})


__all__ = ["PRESETS", "graspkit_backbones"]

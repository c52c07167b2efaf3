"""pydantic models that validate composed configs at each entry point."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PositiveInt, ValidationError, model_validator

from graspkit.core.errors import ConfigError
from graspkit.registry import get_registry


class ComponentConfig(BaseModel):
    """Which registered component fills a slot and the keyword options for its factory.

    The ``slot`` is supplied by the enclosing model (see :meth:`for_slot`)."""

    model_config = ConfigDict(extra="forbid")
    name: str
    options: dict[str, Any] = Field(default_factory=dict)

    def check(self, slot: str) -> ComponentConfig:
        from graspkit.config.store import accepted_options

        reg = get_registry()
        valid = reg.names(slot)
        if self.name not in valid:
            raise ValueError(f"unknown {slot} {self.name!r}; valid choices: {valid}")
        names, var_kw = accepted_options(reg.get(slot, self.name).factory)
        unknown = sorted(set(self.options) - names)
        if unknown and not var_kw:
            raise ValueError(f"{slot} {self.name!r} has no option(s) {unknown}; valid options: {sorted(names)}")
        return self

    def build(self, slot: str) -> Any:
        return get_registry().create(slot, self.name, **self.options)


class RoundtripConfig(BaseModel):
    """The ``graspkit roundtrip`` job: a sample grasp set through every codec (or the one
    selected in the ``representation`` group), with a cross-conversion matrix."""

    model_config = ConfigDict(extra="forbid")
    representation: ComponentConfig
    representations: Literal["all", "selected"] | list[str] = "all"
    sample: str = Field("bundled", description="'bundled' (graspkit/assets/sample_grasps.npz) or 'random'")
    n_grasps: PositiveInt = 1000
    seed: int = 0
    backend: Literal["numpy", "torch"] = "numpy"
    dtype: Literal["float32", "float64"] = "float64"
    angle_policy: Literal["clamp", "raise"] = "clamp"
    output: str | None = "roundtrip.json"

    @model_validator(mode="after")
    def _components(self) -> RoundtripConfig:
        self.representation.check("representation")
        if isinstance(self.representations, list):
            valid = get_registry().names("representation")
            bad = [n for n in self.representations if n not in valid]
            if bad:
                raise ValueError(f"representations: unknown {bad}; valid choices: {valid}")
        return self

    def selected_names(self) -> list[str]:
        if self.representations == "all":
            return get_registry().names("representation")
        if self.representations == "selected":
            return [self.representation.name]
        return list(self.representations)


def validate_config(model: type[BaseModel], cfg: Any) -> Any:
    """Resolve a Hydra/OmegaConf config and validate it with ``model``; any error becomes a
    :class:`ConfigError` that lists every problem with its key path (a renamed key given in
    its old name: a ConfigError naming the new one, :func:`graspkit.config.hydra.check_renamed_keys`)."""
    from omegaconf import DictConfig, OmegaConf

    from graspkit.config.hydra import check_renamed_keys

    data = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
    if isinstance(data, dict):
        data = {k: v for k, v in data.items() if k != "hydra"}
        check_renamed_keys([str(k) for k in data if k not in model.model_fields])
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "<root>"
            given = err.get("input")
            shown = "" if given is None or isinstance(given, dict | list) else f" (got {given!r})"
            lines.append(f"  {loc}: {err['msg']}{shown}")
        raise ConfigError(f"invalid {model.__name__} configuration:\n" + "\n".join(lines)) from None

"""Hydra + pydantic configuration.

* Hydra composes: the packaged primary configs live in ``graspkit/conf`` (``pkg://graspkit.conf``);
  one config group per plugin slot (``representation``, ``detector``, ``normal_source``,
  ``backbone``, ``head``) is filled *from the registry* by :func:`register_component_configs`,
  so graspkit's config tree names no codec: installing a plugin adds its options.
* pydantic validates the composed, resolved config at each entry point
  (``extra="forbid"``): a typo, an unknown plugin name or an option the component's
  factory does not take fails with a message listing the valid choices.
"""

from graspkit.config.schema import ComponentConfig, RoundtripConfig, validate_config
from graspkit.config.store import CONFIG_MODULE, component_node, compose_config, register_component_configs

__all__ = [
    "CONFIG_MODULE",
    "ComponentConfig",
    "RoundtripConfig",
    "component_node",
    "compose_config",
    "register_component_configs",
    "validate_config",
]

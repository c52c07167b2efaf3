"""Hydra composes, pydantic validates: config groups from the registry, clear errors."""

from __future__ import annotations

import pytest
from hydra.errors import MissingConfigException
from omegaconf import OmegaConf

from graspkit.config import RoundtripConfig, compose_config, register_component_configs, validate_config
from graspkit.core.errors import ConfigError
from graspkit.registry import SLOT_HOOKS, get_registry

compose_app = compose_config


def test_default_roundtrip_config_composes_and_validates():
    cfg = compose_app("roundtrip")
    conf = validate_config(RoundtripConfig, cfg)
    assert conf.representation.name == "monograsp"
    assert conf.selected_names() == get_registry().names("representation")


def test_every_slot_is_a_config_group_filled_from_the_registry():
    from hydra.core.config_store import ConfigStore

    register_component_configs()
    repo = ConfigStore.instance().repo
    reg = get_registry()
    for slot in SLOT_HOOKS:
        names = {k.removesuffix(".yaml") for k in repo.get(slot, {})} if reg.names(slot) else set()
        assert set(reg.names(slot)) <= names, slot
    # a backbone option node carries the factory's defaults
    cfg = compose_app("roundtrip", ["+backbone=timm"])
    assert cfg.backbone.name == "timm" and cfg.backbone.options.in_chans == 3


def test_group_override_selects_another_codec():
    cfg = compose_app("roundtrip", ["representation=l2g", "representations=selected"])
    conf = validate_config(RoundtripConfig, cfg)
    assert conf.selected_names() == ["l2g"]


def test_unknown_group_option_lists_available_options():
    with pytest.raises(MissingConfigException) as exc:
        compose_app("roundtrip", ["representation=monograps"])
    assert "monograsp" in str(exc.value) and "contact_graspnet" in str(exc.value)


def test_typo_in_a_key_is_rejected_by_pydantic():
    cfg = compose_app("roundtrip", ["+n_grasp=10"])
    with pytest.raises(ConfigError, match=r"n_grasp.*[Ee]xtra"):
        validate_config(RoundtripConfig, cfg)


def test_unknown_component_option_lists_valid_options():
    cfg = compose_app("roundtrip", ["+representation.options.bogus=1"])
    with pytest.raises(ConfigError, match=r"no option\(s\) \['bogus'\]"):
        validate_config(RoundtripConfig, cfg)


def test_unknown_name_in_a_list_lists_valid_choices():
    cfg = compose_app("roundtrip", ["representations=[l2g,nope]"])
    with pytest.raises(ConfigError) as exc:
        validate_config(RoundtripConfig, cfg)
    assert "nope" in str(exc.value) and "contact_graspnet" in str(exc.value)


def test_bad_literal_value_is_rejected():
    cfg = compose_app("roundtrip", ["backend=jax"])
    with pytest.raises(ConfigError, match="backend"):
        validate_config(RoundtripConfig, cfg)


def test_unknown_name_bypassing_hydra_groups_is_rejected():
    data = OmegaConf.to_container(compose_app("roundtrip"))
    data["representation"]["name"] = "nope"
    with pytest.raises(ConfigError, match=r"unknown representation 'nope'; valid choices"):
        validate_config(RoundtripConfig, data)


@pytest.mark.parametrize(
    "app", ["generate", "infer", "import_bop", "export_bop", "train", "evaluate", "evaluate_scenes"]
)
def test_every_app_names_its_output_directory_output_dir(app):
    cfg = compose_app(app)
    assert "output_dir" in cfg and "out_dir" not in cfg


@pytest.mark.parametrize("override", ["out_dir=data/x", "+out_dir=data/x", "++out_dir=data/x"])
def test_the_old_out_dir_key_names_its_new_name(override):
    with pytest.raises(ConfigError, match=r"out_dir= was renamed output_dir="):
        compose_app("generate", [override])


def test_the_old_out_dir_key_fails_on_the_command_line(tmp_path, capsys):
    from graspkit.cli import main

    assert main(["generate", f"out_dir={tmp_path}", f"hydra.run.dir={tmp_path / 'run'}"]) == 2
    assert "out_dir= was renamed output_dir=" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()  # refused before Hydra ran the job


def test_the_old_out_dir_key_is_refused_in_a_config_document():
    from graspkit.data.generate import GenerateConfig

    with pytest.raises(ConfigError, match=r"out_dir= was renamed output_dir="):
        validate_config(GenerateConfig, {"out_dir": "data/x"})

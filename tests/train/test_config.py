"""The train app's config: composition (presets, slots) and validation errors."""

from __future__ import annotations

import pytest

from graspkit.config import compose_config, validate_config
from graspkit.core.errors import ConfigError
from graspkit.train.app import train_task
from graspkit.train.config import TrainConfig


def _conf(*overrides: str) -> TrainConfig:
    return validate_config(TrainConfig, compose_config("train", list(overrides)))


def test_defaults_are_the_quick_preset_on_the_paper_pipeline():
    conf = _conf()
    assert (conf.representation.name, conf.detector.name, conf.normal_source.name) == (
        "monograsp",
        "heatmap",
        "learned",
    )
    assert (conf.head.name, conf.backbone.name) == ("dwa", "resnet18")
    assert conf.train.stages == ["detector", "normals", "dwa"] and conf.train.dwa_normals == "gt"
    assert conf.crop.size == 48 and conf.train.dwa.batch_size == 32
    assert conf.data.train == "data/familiar_seen" and conf.data.test == "data/familiar_unseen"
    assert conf.output_dir is None and conf.resume is False


def test_paper_preset_pins_the_reference_settings():
    conf = _conf("preset=paper")
    det, nrm, dwa = conf.train.detector, conf.train.normals, conf.train.dwa
    assert (det.optimizer, det.lr, det.batch_size, det.epochs) == ("adam", 1e-4, 2, 30)
    assert (dwa.optimizer, dwa.lr, dwa.batch_size, dwa.epochs) == ("adam", 1.25e-4, 32, 30)
    assert (dwa.scheduler, dwa.milestones, dwa.gamma) == ("multistep", [15, 20], 0.1)
    assert (nrm.optimizer, nrm.scheduler, nrm.batch_size, nrm.grad_clip_norm) == ("adamw", "onecycle", 4, 0.1)
    assert conf.backbone.name == "swin_base_paper" and conf.crop.size == 112
    assert conf.detector.options["backbone"] == "dla34" and conf.detector.options["head_channels"] == 256
    assert conf.normal_source.options["backbone"] == "tf_efficientnet_b5"  # Bae et al.'s encoder
    # a command-line choice or option wins over the preset's
    assert _conf("preset=paper", "backbone=resnet18").backbone.name == "resnet18"
    assert _conf("preset=paper", "detector.options.backbone=resnet34").detector.options["backbone"] == "resnet34"


def test_paper_component_options_apply_only_to_their_component():
    conf = _conf("preset=paper", "detector=oracle", "normal_source=none")  # validates: nothing stray added
    assert conf.detector.options == {} and conf.normal_source.options == {"closing_direction": False}  # its default
    assert _conf("detector=oracle").detector.options == {}


def test_pipeline_config_drops_the_head_options_the_pipeline_supplies():
    conf = _conf("normal_source=none")
    assert {"backbone", "in_chans"} <= set(conf.head.options)  # listed by the head's config group
    head = conf.pipeline_config().head
    assert head.name == "dwa" and not {"backbone", "in_chans", "backbone_kwargs"} & set(head.options)
    assert conf.pipeline_config().normal_source.name == "none"


@pytest.mark.parametrize("source", ["learned", "from_depth", "oracle"])
def test_closing_direction_is_a_normal_source_option_of_train_and_infer(source):
    """The normal sources' config nodes list closing_direction (default true, the paper's); the
    override reaches the pipeline config of `graspkit train` and of `graspkit infer`."""
    from graspkit.infer.app import InferConfig

    assert _conf(f"normal_source={source}").normal_source.options["closing_direction"] is True
    conf = _conf(f"normal_source={source}", "normal_source.options.closing_direction=false", "head=dense")
    assert conf.pipeline_config().normal_source.options["closing_direction"] is False
    infer = validate_config(InferConfig, compose_config("infer", [
        "scene=bundled", f"normal_source={source}", "normal_source.options.closing_direction=false"]))  # fmt: skip
    assert infer.pipeline_config().normal_source.options["closing_direction"] is False
    assert _conf("normal_source=none").normal_source.options == {"closing_direction": False}


def test_a_bad_closing_direction_fails_when_the_pipeline_is_built():
    from graspkit.pipeline import GraspPipeline

    conf = _conf("normal_source=oracle", "detector=oracle", "normal_source.options.closing_direction=maybe")
    with pytest.raises(ConfigError, match=r"closing_direction must be true or false, got 'maybe'"):
        GraspPipeline.from_config(conf.pipeline_config())
    conf = _conf("normal_source=none", "detector=oracle", "normal_source.options.closing_direction=true")
    with pytest.raises(ConfigError, match="closing_direction must be false"):
        GraspPipeline.from_config(conf.pipeline_config())


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["+nope=1"], "nope"),
        (["train.stages=[detector,unknown]"], "stages"),
        (["train.stages=[dwa,dwa]"], "at most once"),
        (["train.dwa_normals=source", "train.stages=[dwa,normals]"], "before dwa"),
        (["train.dwa.milestones=[20,15]", "train.dwa.scheduler=multistep"], "strictly increasing"),
        (["train.detector.scheduler=multistep"], "needs milestones"),
        (["train.detector.milestones=[3]"], "only used by scheduler"),
        (["train.dwa.batch_size=1"], "BatchNorm"),
        (["train.detector.lr=0"], "train.detector.lr"),
        (["eval.objective=accuracy"], "objective"),
        (["device=tpu"], "device"),
        (["+detector.options.nope=3"], "no option"),
        (["head.options.backbone_kwargs={drop_rate: 0.1}"], "backbone.options"),
        (["data.depth_source=lidar"], "data.depth_source"),
    ],
)
def test_validation_errors_name_the_key(overrides, match):
    with pytest.raises(ConfigError, match=match):
        _conf(*overrides)


def test_unknown_slot_choice_is_a_compose_error():
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match="backbone"):
        compose_config("train", ["backbone=nope"])


def test_train_task_needs_an_output_dir_outside_hydra():
    with pytest.raises(ConfigError, match="output_dir"):
        train_task(compose_config("train", []))


def test_resume_key_ignores_only_run_settings():
    a = _conf("resume=true", "train.max_steps=3", "eval.radius_px=2", "threads=1", "progress=false").resume_key()
    assert a == _conf().resume_key()
    assert _conf("seed=1").resume_key() != _conf().resume_key()
    assert _conf("train.dwa.lr=0.5").resume_key() != _conf().resume_key()

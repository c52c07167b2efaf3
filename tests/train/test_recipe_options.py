"""Training options of the CPU recipe: component initialisation from a saved pipeline (``train.init``),
photometric augmentation, linear warm-up, and a dense-head run end to end."""

from __future__ import annotations

import pytest
import torch

from graspkit.pipeline.checkpoint import CheckpointConfigError, load_component_weights
from graspkit.train.augment import AugmentConfig, augment_images
from graspkit.train.trainer import _step_with_warmup, run_training


@pytest.fixture(scope="module")
def dense_run(tmp_path_factory, tiny_config):
    """A 1-epoch run of the detector and a dense head without normals on the tiny set."""
    out = tmp_path_factory.mktemp("dense") / "run"
    conf = tiny_config(out, "head=dense", "normal_source=none", "train.stages=[detector,dwa]",
                       "train.augment.brightness=0.2", "train.dwa.warmup_steps=2")  # fmt: skip
    return out, conf, run_training(conf, out, overrides=[])


def test_a_dense_head_trains_and_predicts(dense_run, tiny_root):
    from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
    from graspkit.pipeline.checkpoint import load_pipeline

    out, _, result = dense_run
    assert result.completed and result.stages["dwa"]["unit"] == "images"
    assert (out / "metrics.json").is_file()
    pipeline = load_pipeline(out)
    assert type(pipeline.head).__name__ == "DenseFieldHead"
    ds = GraspSceneDataset(tiny_root)
    pred = pipeline.predict(collate_grasp_scenes([ds[0]]))
    assert pred.grasps[0].frame == "base" and len(pred.keypoints) == 1


def test_init_copies_one_component_and_checks_it_is_the_same(dense_run, tiny_config, tmp_path):
    out, _, _ = dense_run
    conf = tiny_config(tmp_path / "b", "head=dense", "normal_source=none", "train.stages=[]",
                       f"train.init.detector={out}", f"train.init.head={out}")  # fmt: skip
    result = run_training(conf, tmp_path / "b", overrides=[])
    assert result.completed
    from safetensors.torch import load_file

    a = load_file(str(out / "model" / "weights.safetensors"))
    b = load_file(str(tmp_path / "b" / "model" / "weights.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    # a detector with other options does not take those weights
    from graspkit.pipeline import GraspPipeline

    other = tiny_config(None, "head=dense", "normal_source=none", "detector.options.head_channels=8")
    pipe = GraspPipeline.from_config(other.pipeline_config())
    expected = other.pipeline_config().model_dump(mode="json")["detector"]
    with pytest.raises(CheckpointConfigError, match="do not transfer"):
        load_component_weights(pipe, "detector", out, expected=expected)
    with pytest.raises(CheckpointConfigError, match="not one of"):
        load_component_weights(pipe, "backbone", out)
    # options that shape only the loss (the head's loss_options, e.g. near_radius) may differ
    tuned = tiny_config(None, "head=dense", "normal_source=none", "head.options.near_radius=6.0")
    pipe = GraspPipeline.from_config(tuned.pipeline_config())
    assert pipe.head.near_radius == 6.0
    head_cfg = tuned.pipeline_config().model_dump(mode="json")["head"]
    load_component_weights(pipe, "head", out, expected=head_cfg)
    saved = load_file(str(out / "model" / "weights.safetensors"))
    assert all(torch.equal(v, saved[f"head.{k}"]) for k, v in pipe.head.state_dict().items())
    # mirror_angles is a loss option too; approach_side is the pipeline's and reaches the checkpoint
    mirrored = tiny_config(None, "head=dense", "normal_source=none", "head.options.mirror_angles=true",
                           "approach_side=camera")  # fmt: skip
    pipe = GraspPipeline.from_config(mirrored.pipeline_config())
    assert pipe.head.mirror_angles and pipe.approach_side == "camera"
    load_component_weights(pipe, "head", out, expected=mirrored.pipeline_config().model_dump(mode="json")["head"])
    widened = tiny_config(None, "head=dense", "normal_source=none", "head.options.head_channels=4")
    with pytest.raises(CheckpointConfigError, match="do not transfer"):
        load_component_weights(GraspPipeline.from_config(widened.pipeline_config()), "head", out,
                               expected=widened.pipeline_config().model_dump(mode="json")["head"])  # fmt: skip


def test_init_adds_or_drops_the_detectors_objectness_branch(dense_run, tiny_config, tmp_path):
    """A detector trained without the objectness branch initialises one with it: every shared weight
    is copied, the branch keeps its fresh initialisation; and back, the branch is not loaded."""
    from safetensors.torch import load_file

    from graspkit.pipeline import GraspPipeline

    out, _, _ = dense_run
    saved = load_file(str(out / "model" / "weights.safetensors"))
    conf = tiny_config(None, "head=dense", "normal_source=none", "detector.options.objectness_weight=1.0")
    torch.manual_seed(3)
    pipe = GraspPipeline.from_config(conf.pipeline_config())
    fresh = {k: v.clone() for k, v in pipe.detector.objectness.state_dict().items()}
    load_component_weights(pipe, "detector", out, expected=conf.pipeline_config().model_dump(mode="json")["detector"])
    state = pipe.detector.state_dict()
    shared = [k for k in state if not k.startswith("objectness.")]
    assert shared and all(torch.equal(state[k], saved[f"detector.{k}"]) for k in shared)
    assert all(torch.equal(v, fresh[k]) for k, v in pipe.detector.objectness.state_dict().items())
    # a detector with the branch, saved, initialises one without it (the branch is not loaded)
    from graspkit.pipeline.checkpoint import config_document, save_model

    with_branch = save_model(
        tmp_path / "with_branch", pipe, config_document(conf.pipeline_config().model_dump(mode="json"), None)
    )
    plain = tiny_config(None, "head=dense", "normal_source=none")
    back = GraspPipeline.from_config(plain.pipeline_config())
    load_component_weights(
        back, "detector", with_branch, expected=plain.pipeline_config().model_dump(mode="json")["detector"]
    )
    assert back.detector.objectness is None
    assert all(torch.equal(v, state[k]) for k, v in back.detector.state_dict().items())
    # other options still do not transfer, with or without the branch
    other = tiny_config(None, "head=dense", "normal_source=none", "detector.options.objectness_weight=1.0",
                        "detector.options.head_channels=8")  # fmt: skip
    with pytest.raises(CheckpointConfigError, match="do not transfer"):
        load_component_weights(GraspPipeline.from_config(other.pipeline_config()), "detector", out,
                               expected=other.pipeline_config().model_dump(mode="json")["detector"])  # fmt: skip


# ----------------------------------------------------------------------------- a no-normals head into one with normals
_LEARNED_NO_N_X = {"name": "learned", "options": {"backbone": "test_resnet", "closing_direction": False}}


def _dense_config(normal_source, backbone="tiny_test", **head_options):
    """A tiny dense pipeline (no dataset needed): oracle detector, the tests' tiny backbone."""
    from graspkit.pipeline import PipelineConfig

    head = {"name": "dense", "options": {"neck_channels": 8, "head_channels": 8, **head_options}}
    return PipelineConfig(representation={"name": "monograsp"}, detector={"name": "oracle"},
                          normal_source=normal_source, head=head, backbone={"name": backbone})  # fmt: skip


def _save(directory, cfg, seed=0):
    from graspkit.pipeline import GraspPipeline
    from graspkit.pipeline.checkpoint import config_document, save_model

    torch.manual_seed(seed)
    pipe = GraspPipeline.from_config(cfg)
    save_model(directory, pipe, config_document(cfg.model_dump(mode="json"), None))
    return pipe


def _init_head(cfg, directory):
    from graspkit.pipeline import GraspPipeline

    torch.manual_seed(7)
    pipe = GraspPipeline.from_config(cfg)
    load_component_weights(pipe, "head", directory, expected=cfg.model_dump(mode="json")["head"])
    return pipe


def test_init_gives_a_no_normals_dense_head_normal_inputs(tmp_path, caplog):
    """train.init.head of a head trained with normal_source=none into a pipeline whose learned normals
    are only head inputs (closing_direction=false): the same function, the normal channels at zero."""
    import logging

    saved = _save(tmp_path / "none", _dense_config({"name": "none"}, in_chans=3))  # a node's default in_chans
    with caplog.at_level(logging.INFO, logger="graspkit.components.dense"):
        pipe = _init_head(_dense_config(_LEARNED_NO_N_X), tmp_path / "none")
    [line] = [r.getMessage() for r in caplog.records if r.name == "graspkit.components.dense"]
    assert "inflated from 3 to 6 image channels (trained with normal_source=none)" in line
    assert pipe.head.in_chans == 6 and pipe.head.field_names == saved.head.field_names
    [key] = pipe.head.input_conv_keys()
    old, new = saved.head.state_dict(), pipe.head.state_dict()
    assert torch.equal(new[key][:, [0, 1, 2, 6]], old[key]) and not new[key][:, 3:6].any()
    assert all(torch.equal(v, old[k]) for k, v in new.items() if k != key)
    # the pipeline with normals predicts the saved pipeline's fields, whatever its (untrained) normals
    image = torch.rand(1, 3, 32, 48, generator=torch.Generator().manual_seed(0))
    plane = torch.full((1, 1, 32, 48), 0.6)
    saved.eval(), pipe.eval()
    with torch.no_grad():
        want = saved.head(image, plane)
        got = pipe.head(pipe.head_input(image, pipe.normal_source({"image": image})), plane)
    assert all(torch.allclose(got[k], want[k], rtol=0.0, atol=1e-6) for k in want)


def test_init_refuses_other_fields_the_reverse_and_other_options(tmp_path):
    from graspkit.pipeline.checkpoint import CheckpointError

    _save(tmp_path / "none", _dense_config({"name": "none"}))
    # normals that provide n_x (the paper's default): this head has no n_x branch
    paper = _dense_config({"name": "learned", "options": {"backbone": "test_resnet"}})
    with pytest.raises(CheckpointConfigError, match=r"init\.head=.*other fields are other output branches"):
        _init_head(paper, tmp_path / "none")
    # a head with normal inputs does not initialise one without
    _save(tmp_path / "normals", _dense_config(_LEARNED_NO_N_X))
    with pytest.raises(CheckpointConfigError, match=r"reads 6 image channels.*does not initialise one without"):
        _init_head(_dense_config({"name": "none"}), tmp_path / "normals")
    # any other difference still fails as before: another head option, another backbone
    with pytest.raises(CheckpointConfigError, match="do not transfer"):
        _init_head(_dense_config(_LEARNED_NO_N_X, head_channels=4), tmp_path / "none")
    with pytest.raises(CheckpointError, match="weights do not fit"):
        _init_head(_dense_config(_LEARNED_NO_N_X, backbone="mobilenetv3_small"), tmp_path / "none")
    # the normal network's closing_direction is an inference option: train.init.normal_source crosses it
    from graspkit.pipeline import GraspPipeline

    _save(tmp_path / "paper", paper)
    pipe = GraspPipeline.from_config(_dense_config(_LEARNED_NO_N_X))
    expected = _dense_config(_LEARNED_NO_N_X).model_dump(mode="json")["normal_source"]
    load_component_weights(pipe, "normal_source", tmp_path / "paper", expected=expected)


def test_train_init_end_to_end_with_the_normals_as_head_inputs(dense_run, tiny_config, tmp_path, caplog):
    """`graspkit train head=dense normal_source=learned normal_source.options.closing_direction=false
    train.init.head=<no-normals run> train.init.detector=<run> train.init.normal_source=<normals run>
    train.stages=[dwa] train.dwa_normals=source`: the head starts as the no-normals run's, inflated,
    trains on the frozen learned normals' channels, and the saved pipeline regresses n_x."""
    import logging

    from safetensors.torch import load_file

    from graspkit.pipeline.checkpoint import load_pipeline

    out, _, _ = dense_run
    normals_run = tmp_path / "normals"  # a pipeline with a (here untrained) learned normal network
    normals_conf = tiny_config(None, "head=dense", "normal_source=learned")
    _save(normals_run, normals_conf.pipeline_config(), seed=5)
    conf = tiny_config(tmp_path / "c", "head=dense", "normal_source=learned",
                       "normal_source.options.closing_direction=false", "train.stages=[dwa]",
                       "train.dwa_normals=source", f"train.init.detector={out}", f"train.init.head={out}",
                       f"train.init.normal_source={normals_run}")  # fmt: skip
    assert conf.normal_source.options["closing_direction"] is False
    with caplog.at_level(logging.INFO, logger="graspkit.components.dense"):
        result = run_training(conf, tmp_path / "c", overrides=[])
    assert result.completed and result.stages["dwa"]["unit"] == "images"
    assert any("inflated from 3 to 6 image channels" in r.getMessage() for r in caplog.records)
    pipe = load_pipeline(tmp_path / "c")
    assert pipe.head.in_chans == 6 and "n_x" in pipe.head.field_names
    assert "closing_direction" not in pipe.provided_by_role
    trained = load_file(str(tmp_path / "c" / "model" / "weights.safetensors"))
    nrm = load_file(str(normals_run / "weights.safetensors"))
    det = load_file(str(out / "model" / "weights.safetensors"))
    assert all(torch.equal(trained[k], v) for k, v in nrm.items() if k.startswith("normal_source."))  # frozen
    assert all(torch.equal(trained[k], v) for k, v in det.items() if k.startswith("detector."))
    [key] = pipe.head.input_conv_keys()
    assert trained[f"head.{key}"][:, 3:6].abs().sum() > 0  # the normal inputs' weights were trained


def test_augmentation_is_seeded_photometric_and_off_by_default():
    image = torch.rand(3, 3, 8, 10, generator=torch.Generator().manual_seed(0))
    assert augment_images(image, AugmentConfig(), torch.Generator()) is image
    cfg = AugmentConfig(brightness=0.3, contrast=0.3, saturation=0.3, noise_std=0.02)
    a = augment_images(image, cfg, torch.Generator().manual_seed(5))
    b = augment_images(image, cfg, torch.Generator().manual_seed(5))
    assert torch.equal(a, b) and not torch.equal(a, image)
    assert a.shape == image.shape and float(a.min()) >= 0.0 and float(a.max()) <= 1.0
    # brightness alone scales each image by one factor in [0.7, 1.3]
    only = augment_images(image * 0.5, AugmentConfig(brightness=0.3), torch.Generator().manual_seed(1))
    ratio = only / (image * 0.5)
    for r in ratio:
        assert torch.allclose(r, r.flatten()[0].expand_as(r), atol=1e-5) and 0.7 <= float(r.flatten()[0]) <= 1.3


def test_warmup_scales_the_first_steps_linearly():
    p = torch.nn.Parameter(torch.zeros(1))
    opt = torch.optim.SGD([p], lr=1.0)
    moves = []
    for step in range(5):
        p.grad = torch.ones(1)
        before = float(p)
        _step_with_warmup(opt, step, 4)
        moves.append(before - float(p))
        assert opt.param_groups[0]["lr"] == 1.0  # restored for the scheduler
    assert moves == pytest.approx([0.25, 0.5, 0.75, 1.0, 1.0])


def test_half_copy_is_stamped_and_close_to_the_original(dense_run, tmp_path):
    from safetensors.torch import load_file

    from graspkit.cli import main
    from graspkit.pipeline.checkpoint import load_pipeline, verify_checkpoint

    out, _, _ = dense_run
    assert main(["checkpoint", "half", str(out), str(tmp_path / "half")]) == 0
    verify_checkpoint(tmp_path / "half")
    w = load_file(str(tmp_path / "half" / "weights.safetensors"))
    ref = load_file(str(out / "model" / "weights.safetensors"))
    assert w.keys() == ref.keys()
    assert all(w[k].dtype == torch.float16 for k in w if ref[k].is_floating_point())
    a, b = load_pipeline(out), load_pipeline(tmp_path / "half")
    sa, sb = a.state_dict(), b.state_dict()
    assert all(
        torch.allclose(sa[k].float(), sb[k].float(), rtol=1e-3, atol=1e-4) for k in sa if sa[k].is_floating_point()
    )


def test_training_reads_a_list_of_roots(tiny_config, tiny_root, tmp_path):
    """``data.train=[a,b]``: the training set is both roots (scene ids may recur); the same root
    twice is refused when the datasets are built."""
    import shutil

    from graspkit.core.errors import ConfigError
    from graspkit.train.trainer import _datasets

    copy = tmp_path / "copy"
    shutil.copytree(tiny_root, copy)
    conf = tiny_config(None, f"data.train=[{tiny_root},{copy}]")
    assert conf.data.train == [str(tiny_root), str(copy)]
    pipe_rep = "monograsp"
    train, test = _datasets(conf, pipe_rep)
    assert len(train) == 2 * len(test) and train.roots == (tiny_root, copy)
    with pytest.raises(ConfigError, match="more than once"):
        _datasets(tiny_config(None, f"data.train=[{tiny_root},{tiny_root}]"), pipe_rep)


def test_a_normal_network_transfers_across_its_loss_options(tmp_path):
    """The bundled normal network (its config records object_weight 20, the recipe's step 1)
    initialises one built with object_weight 4 and cos_skip: those options shape only the loss;
    another backbone does not take the weights."""
    import copy

    from graspkit.bundled import bundled_model_dir
    from graspkit.components.normals import LearnedNormalSource
    from graspkit.pipeline import GraspPipeline
    from graspkit.pipeline.checkpoint import read_config
    from graspkit.pipeline.pipeline import PipelineConfig

    assert set(LearnedNormalSource.loss_options) == {"object_weight", "cos_skip"}
    src = bundled_model_dir("model")
    doc = read_config(src)["pipeline"]
    assert doc["normal_source"]["options"]["object_weight"] == 20.0
    tuned = copy.deepcopy(doc)
    tuned["normal_source"]["options"].update(object_weight=4.0, cos_skip=0.99)
    pipe = GraspPipeline.from_config(PipelineConfig.model_validate(tuned))
    load_component_weights(pipe, "normal_source", src, expected=tuned["normal_source"])
    assert pipe.normal_source.object_weight == 4.0
    from safetensors.torch import load_file

    saved = load_file(str(src / "weights.safetensors"))
    assert all(torch.equal(v.half(), saved[f"normal_source.{k}"]) for k, v in pipe.normal_source.state_dict().items()
               if f"normal_source.{k}" in saved and saved[f"normal_source.{k}"].dtype == torch.float16)  # fmt: skip
    other = copy.deepcopy(doc)
    other["normal_source"]["options"]["backbone"] = "resnet18"
    with pytest.raises(CheckpointConfigError, match="do not transfer"):
        load_component_weights(GraspPipeline.from_config(PipelineConfig.model_validate(other)), "normal_source", src,
                               expected=other["normal_source"])  # fmt: skip

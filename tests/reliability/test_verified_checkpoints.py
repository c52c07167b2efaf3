"""Checkpoints carry the sha256 of their files and of their config; every load failure is a
CheckpointError naming the file (issue 12, finding 1)."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from safetensors.torch import load_file, save_file
from torch import nn

from graspkit.bundled import MODELS, bundled_model_dir
from graspkit.cli import main
from graspkit.core.errors import GraspkitError
from graspkit.pipeline.checkpoint import (
    CONFIG_FILE,
    WEIGHTS_FILE,
    CheckpointError,
    config_document,
    load_pipeline,
    load_weights,
    read_config,
    save_model,
    stamp_checkpoint,
    verify_checkpoint,
)
from graspkit.train.checkpoint import Checkpointer


@pytest.fixture
def model_copy(tmp_path):
    d = tmp_path / "model"
    shutil.copytree(bundled_model_dir("model"), d)
    return d


@pytest.mark.parametrize("name", MODELS)
def test_bundled_models_carry_and_pass_their_digests(name):
    digests = verify_checkpoint(bundled_model_dir(name))
    assert set(digests) == {WEIGHTS_FILE, CONFIG_FILE} and all(len(h) == 64 for h in digests.values())


def test_scaled_weights_are_refused(model_copy):
    """Regression: scaling a few hundred weights (all still finite) gave grasps 0.37 m off, rc 0."""
    w = load_file(str(model_copy / WEIGHTS_FILE))
    key = next(k for k, v in w.items() if v.is_floating_point() and v.numel() >= 300)
    flat = w[key].flatten().clone()
    flat[:300] *= 1.5
    w[key] = flat.reshape(w[key].shape)
    assert all(bool(torch.isfinite(v).all()) for v in w.values() if v.is_floating_point())
    save_file(w, str(model_copy / WEIGHTS_FILE), metadata={"format": "pt"})
    with pytest.raises(CheckpointError, match=rf"{WEIGHTS_FILE}: sha256 mismatch"):
        load_pipeline(model_copy)


def test_truncated_weights_are_a_checkpoint_error(model_copy):
    """Regression: a truncated weights file ended in a raw SafetensorError."""
    p = model_copy / WEIGHTS_FILE
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    with pytest.raises(CheckpointError, match=rf"{WEIGHTS_FILE}: sha256 mismatch"):
        load_pipeline(model_copy)
    stamp_target = model_copy  # even trusted by stamping, a truncated file is not a safetensors file
    with pytest.raises(CheckpointError, match=rf"{WEIGHTS_FILE}: not a readable safetensors file"):
        stamp_checkpoint(stamp_target)


def test_edited_config_is_refused(model_copy):
    p = model_copy / CONFIG_FILE
    doc = json.loads(p.read_text())
    doc["pipeline"]["top_k"] = 3
    p.write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=rf"{CONFIG_FILE}: config sha256 mismatch"):
        load_pipeline(model_copy)


def test_unstamped_checkpoint_is_refused_until_stamped(model_copy):
    p = model_copy / CONFIG_FILE
    doc = json.loads(p.read_text())
    doc.pop("integrity")
    p.write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match=r"carries no integrity digests.*graspkit checkpoint stamp"):
        load_pipeline(model_copy)
    stamped = stamp_checkpoint(model_copy)
    assert stamped[WEIGHTS_FILE] == read_config(bundled_model_dir("model"))["integrity"]["files"][WEIGHTS_FILE]
    assert load_pipeline(model_copy).detector is not None


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda d: (d / WEIGHTS_FILE).unlink(), "no weights"),
        (lambda d: (d / CONFIG_FILE).unlink(), rf"{CONFIG_FILE}: missing"),
        (lambda d: (d / CONFIG_FILE).write_text("{not json"), rf"{CONFIG_FILE}: unreadable JSON"),
        (lambda d: (d / CONFIG_FILE).write_text("[1, 2]"), rf"{CONFIG_FILE}: expected a JSON object"),
        (lambda d: (d / CONFIG_FILE).write_bytes(b"\xff\xfe"), rf"{CONFIG_FILE}: unreadable JSON"),
    ],
)
def test_every_load_failure_is_a_checkpoint_error(model_copy, damage, match):
    damage(model_copy)
    with pytest.raises(CheckpointError, match=match):
        load_pipeline(model_copy)


def test_unregistered_component_is_a_checkpoint_error(model_copy):
    p = model_copy / CONFIG_FILE
    doc = json.loads(p.read_text())
    doc["pipeline"]["detector"]["name"] = "no_such_detector"
    doc.pop("integrity")
    p.write_text(json.dumps(doc))
    stamp_checkpoint(model_copy)
    with pytest.raises(CheckpointError, match=r"config.json: the saved pipeline config is not valid now.*no_such"):
        load_pipeline(model_copy)


def _tiny(tmp_path):
    torch.manual_seed(0)
    module = nn.Linear(8, 4)
    d = tmp_path / "tiny"
    save_model(d, module, config_document({"representation": {"name": "x"}}, None))
    return d, module


@settings(max_examples=25, deadline=None)
@given(offset=st.integers(min_value=0), bit=st.integers(min_value=0, max_value=7))
def test_any_flipped_bit_of_the_weights_is_caught(tmp_path_factory, offset, bit):
    d, _ = _tiny(tmp_path_factory.mktemp("flip"))
    p = d / WEIGHTS_FILE
    data = bytearray(p.read_bytes())
    data[offset % len(data)] ^= 1 << bit
    p.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=WEIGHTS_FILE):
        verify_checkpoint(d)
    with pytest.raises(CheckpointError, match=WEIGHTS_FILE):
        load_weights(p)


def test_weights_round_trip_through_the_verified_loader(tmp_path):
    d, module = _tiny(tmp_path)
    w = load_weights(d / WEIGHTS_FILE)
    assert set(w) == {"weight", "bias"} and torch.equal(w["weight"], module.weight.detach())


def test_training_state_is_verified(tmp_path):
    ckpt = Checkpointer(tmp_path / "checkpoints")
    d = ckpt.save("step_000000001", nn.Linear(2, 2), config_document({}, None), {"position": {"global_step": 1}})
    assert set(read_config(d)["integrity"]["files"]) == {WEIGHTS_FILE, "state.pt"}
    assert ckpt.load_state(d)["position"] == {"global_step": 1}
    p = d / "state.pt"
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x10
    p.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"state\.pt: sha256 mismatch"):
        ckpt.load_state(d)


def test_cli_verify_and_stamp(model_copy, capsys):
    assert main(["checkpoint", "verify", str(model_copy)]) == 0
    assert "verified" in capsys.readouterr().out
    p = model_copy / WEIGHTS_FILE
    p.write_bytes(p.read_bytes()[:-1])
    assert main(["checkpoint", "verify", str(model_copy)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("graspkit checkpoint: error: ") and WEIGHTS_FILE in err


def test_cli_infer_refuses_a_tampered_checkpoint_in_one_line(model_copy, tmp_path, capsys):
    p = model_copy / WEIGHTS_FILE
    data = bytearray(p.read_bytes())
    data[-100] ^= 0x01
    p.write_bytes(bytes(data))
    rc = main(["infer", "scene=bundled", f"checkpoint={model_copy}", f"output_dir={tmp_path / 'out'}"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "sha256 mismatch" in err and WEIGHTS_FILE in err
    assert "Traceback" not in err
    assert not (tmp_path / "out" / "grasps.npz").exists()


def test_checkpoint_error_is_a_graspkit_error():
    assert issubclass(CheckpointError, GraspkitError) and issubclass(CheckpointError, ValueError)

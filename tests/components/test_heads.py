"""DWA head: branches shaped from FieldSpecs, output parameterisation by units, the L2 loss,
overfitting one batch, the paper's Swin-B preset (7x7x1024 features) and plugin registration."""

from __future__ import annotations

import math

import pytest
import torch

import graspkit
from graspkit.builtin import heads as heads_plugin
from graspkit.components.heads import DWAHead, default_activation, dwa_l2_loss, dwa_l2_terms
from graspkit.core.errors import FieldError, ShapeError, WidthError
from graspkit.core.representation import FieldSpec
from graspkit.registry import Registry

MAX_WIDTH = 0.08
S = 16  # crop side for the fast tests (the paper uses 112)


@pytest.fixture(autouse=True)
def one_thread():
    """The shared CI machine has two cores; one torch thread avoids oversubscription."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def mono_head() -> DWAHead:
    torch.manual_seed(0)
    rep = graspkit.get_representation("monograsp")
    return DWAHead.from_representation(rep, provided={"p", "n_x"}, max_width=MAX_WIDTH, hidden_dim=32)


def _zero_last_layers(head: DWAHead, biases: dict[str, list[float]]) -> None:
    with torch.no_grad():
        for name, bias in biases.items():
            last = head.branches[name][-1]
            last.weight.zero_()
            last.bias.copy_(torch.tensor(bias))


class TestFieldsAndRanges:
    def test_monograsp_fields(self, mono_head):
        assert mono_head.field_names == ("d", "w", "phi")
        assert mono_head.activations == {"d": "depth", "w": "width", "phi": "angle"}
        out = mono_head(10.0 * torch.randn(5, 6, S, S))  # large inputs push every activation far out
        assert {k: tuple(v.shape) for k, v in out.items()} == {"d": (5,), "w": (5,), "phi": (5,)}
        assert (out["d"] >= 1e-3).all()
        assert ((out["w"] >= 0) & (out["w"] <= MAX_WIDTH)).all()
        assert ((out["phi"] >= 0) & (out["phi"] <= math.pi)).all()

    def test_contact_graspnet_fields(self):
        rep = graspkit.get_representation("contact_graspnet")
        head = DWAHead.from_representation(rep, max_width=MAX_WIDTH, hidden_dim=16, in_chans=3)  # minus p, n_x
        assert head.field_names == ("P1", "n_z", "w")
        assert head.activations == {"P1": "identity", "n_z": "unit", "w": "width"}
        out = head(torch.randn(4, 3, S, S))
        assert out["P1"].shape == (4, 3) and out["n_z"].shape == (4, 3) and out["w"].shape == (4,)
        torch.testing.assert_close(torch.linalg.vector_norm(out["n_z"], dim=-1), torch.ones(4))

    def test_exact_parameterisation(self, mono_head):
        head = DWAHead(
            [
                FieldSpec("d", (), "m", "camera", role="depth"),
                FieldSpec("w", (), "m", "none", role="width"),
                FieldSpec("phi", (), "rad", "base"),
                FieldSpec("a", (3,), "1", "camera"),
                FieldSpec("p", (2,), "px", "pixel"),
            ],
            max_width=0.1,
            min_depth=0.01,
            hidden_dim=8,
            in_chans=3,
        )
        _zero_last_layers(head, {"d": [0.5], "w": [-1.0], "phi": [2.0], "a": [3.0, 0.0, 4.0], "p": [7.0, -2.0]})
        out = head(torch.randn(2, 3, S, S))
        torch.testing.assert_close(out["d"], torch.full((2,), math.log1p(math.exp(0.5)) + 0.01))
        torch.testing.assert_close(out["w"], torch.full((2,), 0.1 / (1 + math.exp(1.0))))
        torch.testing.assert_close(out["phi"], torch.full((2,), math.pi / (1 + math.exp(-2.0))))
        torch.testing.assert_close(out["a"], torch.tensor([[0.6, 0.0, 0.8]] * 2))
        torch.testing.assert_close(out["p"], torch.tensor([[7.0, -2.0]] * 2))

    def test_default_activation_table(self):
        # by role, never by name: an unmarked "w" is a plain scalar, a marked "opening" a width
        assert default_activation(FieldSpec("w", (), "m", "none", role="width")) == "width"
        assert default_activation(FieldSpec("opening", (), "m", "none", role="width")) == "width"
        assert default_activation(FieldSpec("w", (), "m", "none")) == "identity"
        assert default_activation(FieldSpec("d", (), "m", "camera", role="depth")) == "depth"
        assert default_activation(FieldSpec("z", (), "m", "camera", role="depth")) == "depth"
        assert default_activation(FieldSpec("d", (), "m", "camera")) == "identity"
        assert default_activation(FieldSpec("phi", (), "rad", "none")) == "angle"
        assert default_activation(FieldSpec("tilt", (), "1", "none", role="angle")) == "angle"
        assert default_activation(FieldSpec("n_x", (3,), "1", "camera")) == "unit"
        assert default_activation(FieldSpec("P1", (3,), "m", "camera")) == "identity"
        assert default_activation(FieldSpec("p", (2,), "px", "pixel")) == "identity"
        assert default_activation(FieldSpec("cos_phi", (), "1", "none")) == "identity"

    def test_activation_override(self):
        fields = [FieldSpec("z", (), "m", "camera")]
        head = DWAHead(fields, max_width=MAX_WIDTH, activations={"z": "depth"}, hidden_dim=8, in_chans=3)
        assert head.activations == {"z": "depth"}
        with pytest.raises(FieldError, match="unknown"):
            DWAHead(fields, max_width=MAX_WIDTH, activations={"y": "depth"}, in_chans=3)
        with pytest.raises(FieldError, match="expected one of"):
            DWAHead(fields, max_width=MAX_WIDTH, activations={"z": "tanh"}, in_chans=3)
        with pytest.raises(FieldError, match="vector"):
            DWAHead(fields, max_width=MAX_WIDTH, activations={"z": "unit"}, in_chans=3)

    def test_bad_construction_and_input(self, mono_head):
        fields = [FieldSpec("w", (), "m", "none")]
        for bad in (0.0, -0.08, float("nan"), "wide", None):
            with pytest.raises(WidthError, match="max_width"):
                DWAHead(fields, max_width=bad)
        with pytest.raises(FieldError, match="non-empty"):
            DWAHead([], max_width=MAX_WIDTH)
        with pytest.raises(FieldError, match="duplicate"):
            DWAHead(fields * 2, max_width=MAX_WIDTH)
        mono = graspkit.get_representation("monograsp")
        with pytest.raises(FieldError, match="covers every field"):
            DWAHead.from_representation(mono, provided=[f.name for f in mono.fields], max_width=0.08)
        with pytest.raises(ShapeError, match="crops"):
            mono_head(torch.randn(2, 3, S, S))


class TestLoss:
    def test_hand_worked(self):
        pred = {"d": torch.tensor([1.0, 2.0]), "w": torch.tensor([0.02, 0.04]), "phi": torch.tensor([0.0, math.pi])}
        target = {"d": torch.zeros(2), "w": torch.tensor([0.0, 0.0]), "phi": torch.tensor([math.pi, 0.0])}
        target["p"] = torch.zeros(2, 2)  # extra targets are ignored
        terms = dwa_l2_terms(pred, target)
        assert float(terms["d"]) == pytest.approx(2.5)  # (1 + 4) / 2
        assert float(terms["w"]) == pytest.approx(0.001)  # (0.0004 + 0.0016) / 2
        assert float(terms["phi"]) == pytest.approx(math.pi**2)  # no wrap-around in [0, pi]
        assert float(dwa_l2_loss(pred, target)) == pytest.approx(2.5 + 0.001 + math.pi**2)
        weighted = dwa_l2_loss(pred, target, {"w": 100.0, "phi": 0.0})
        assert float(weighted) == pytest.approx(2.5 + 0.1)

    def test_vectors_average_over_components(self):
        pred = {"n_z": torch.tensor([[1.0, 0.0, 0.0]])}
        loss = dwa_l2_loss(pred, {"n_z": torch.tensor([[0.0, 1.0, 0.0]])})
        assert float(loss) == pytest.approx(2.0 / 3.0)  # |a - b|^2 = 2 - 2 cos, averaged over 3 components

    def test_no_keypoints_is_zero(self):
        pred = {"d": torch.zeros(0, requires_grad=True)}
        loss = dwa_l2_loss(pred, {"d": torch.zeros(0)})
        loss.backward()
        assert float(loss.detach()) == 0.0 and torch.isfinite(pred["d"].grad).all()

    def test_bad_input(self):
        pred = {"d": torch.zeros(3)}
        with pytest.raises(FieldError, match="'d'"):
            dwa_l2_loss(pred, {"w": torch.zeros(3)})
        with pytest.raises(ShapeError, match="'d'"):
            dwa_l2_loss(pred, {"d": torch.zeros(3, 1)})
        with pytest.raises(FieldError, match="unknown"):
            dwa_l2_loss(pred, {"d": torch.zeros(3)}, {"phi": 2.0})
        with pytest.raises(FieldError, match=">= 0"):
            dwa_l2_loss(pred, {"d": torch.zeros(3)}, {"d": -1.0})
        with pytest.raises(FieldError, match="no fields"):
            dwa_l2_loss({}, {"d": torch.zeros(3)})

    def test_head_loss_uses_its_weights(self):
        head = DWAHead([FieldSpec("d", (), "m", "camera")], max_width=0.08, loss_weights={"d": 3.0}, hidden_dim=8)
        pred, target = {"d": torch.tensor([1.0])}, {"d": torch.tensor([0.0])}
        assert float(head.loss(pred, target)) == pytest.approx(3.0)


def test_overfits_one_batch():
    torch.manual_seed(0)
    rep = graspkit.get_representation("monograsp")
    head = DWAHead.from_representation(rep, provided={"p", "n_x"}, max_width=MAX_WIDTH, hidden_dim=64)
    crops = torch.randn(8, 6, S, S)
    target = {
        "d": torch.rand(8) * 0.5 + 0.3,
        "w": torch.rand(8) * 0.07 + 0.005,
        "phi": torch.rand(8) * 2.8 + 0.2,
    }
    optimiser = torch.optim.Adam(head.parameters(), lr=1e-3)
    losses = []
    for _ in range(50):
        optimiser.zero_grad()
        loss = head.loss(head(crops), target)
        loss.backward()
        optimiser.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0] / 100, losses[::10]


def test_composes_with_a_normal_source_and_crops():
    from graspkit.components.crops import keypoint_crops
    from graspkit.components.normals import FromDepthNormalSource, NoNormalSource

    K = torch.tensor([[[40.0, 0.0, 15.5], [0.0, 40.0, 11.5], [0.0, 0.0, 1.0]]]).expand(2, 3, 3)
    batch = {"image": torch.rand(2, 3, 24, 32), "depth": torch.full((2, 1, 24, 32), 0.6), "K": K}
    keypoints, index = torch.tensor([[3.0, 4.0], [30.0, 20.0], [16.0, 12.0]]), torch.tensor([0, 1, 1])
    rep = graspkit.get_representation("monograsp")
    for source in (FromDepthNormalSource(), NoNormalSource()):
        out = source(batch)
        maps = torch.cat([batch["image"], *(out[k] for k in source.produces)], dim=1)
        crops = keypoint_crops(maps, keypoints, index, radius=4, out_size=S)
        assert crops.shape == (3, 3 + source.out_channels, S, S)
        head = DWAHead.from_representation(rep, max_width=MAX_WIDTH, hidden_dim=8, in_chans=crops.shape[1])
        assert head(crops)["w"].shape == (3,)


def test_registered_through_the_hook():
    # graspkit registers its built-in plugin modules itself, through the same hook
    reg = Registry(autoload=False)
    assert reg.pm.get_plugin("graspkit.builtin.heads") is heads_plugin
    assert reg.get("head", reg.names("head")[0]).distribution == "graspkit"
    assert sorted(reg.names("head")) == ["dense", "dwa"]
    fields = [f for f in graspkit.get_representation("monograsp").fields if f.name not in ("p", "n_x")]
    head = reg.create("head", "dwa", fields=fields, max_width=MAX_WIDTH, backbone="resnet18", in_chans=3)
    assert isinstance(head, DWAHead) and head.in_chans == 3


def test_swin_base_paper_preset_gives_7x7x1024():
    # Built on the meta device: shapes without allocating or running the 87M-parameter model
    # (fast, so not marked slow; a real forward on CPU gives the same shapes in ~10 s).
    rep = graspkit.get_representation("monograsp")
    with torch.device("meta"):
        head = DWAHead.from_representation(rep, max_width=MAX_WIDTH, backbone="swin_base_paper", in_chans=6)
        crops = torch.empty(2, 6, 112, 112)
        features = head.backbone.forward_features(crops)
        out = head(crops)
    assert head.backbone.patch_embed.proj.kernel_size == (2, 2) and head.backbone.patch_embed.proj.in_channels == 6
    assert tuple(features.shape) == (2, 7, 7, 1024)  # timm Swin: NHWC stage-4 map
    assert head.backbone.num_features == 1024
    assert {k: tuple(v.shape) for k, v in out.items()} == {"d": (2,), "w": (2,), "phi": (2,)}

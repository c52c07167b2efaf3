"""``graspkit.components.layers.eval_mode``: eval mode for a block, each module's own flag back."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from graspkit.components.layers import eval_mode


def _model() -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(3, 4, 3), nn.BatchNorm2d(4), nn.Sequential(nn.Dropout(0.5), nn.ReLU()))


def _flags(m: nn.Module) -> list[bool]:
    return [x.training for x in m.modules()]


def test_every_module_in_eval_inside_and_mixed_flags_restored() -> None:
    m = _model()
    m[1].eval()  # a frozen BatchNorm inside a training model
    before = _flags(m)
    assert before == [True, True, False, True, True, True]
    with eval_mode(m) as inner:
        assert inner is m
        assert not any(_flags(m))
    assert _flags(m) == before  # not m.train(True), which would unfreeze the BatchNorm


def test_restored_when_the_block_raises() -> None:
    m = _model()
    with pytest.raises(RuntimeError, match="boom"), eval_mode(m):
        raise RuntimeError("boom")
    assert all(_flags(m))


def test_eval_model_is_not_touched(monkeypatch: pytest.MonkeyPatch) -> None:
    m = _model().eval()
    calls: list[bool] = []
    original = nn.Module.train

    def counting(self: nn.Module, mode: bool = True) -> nn.Module:
        calls.append(mode)
        return original(self, mode)

    monkeypatch.setattr(nn.Module, "train", counting)
    with eval_mode(m):
        assert not any(_flags(m))
    assert calls == []  # nothing to switch, nothing switched
    assert not any(_flags(m))


def test_outputs_are_eval_mode_outputs() -> None:
    torch.manual_seed(0)
    m = _model()
    x = torch.randn(2, 3, 8, 8)
    with torch.no_grad(), eval_mode(m):
        got = m(x)
    m.eval()
    with torch.no_grad():
        want = m(x)
    assert torch.equal(got, want)  # BatchNorm's running statistics, dropout off: deterministic

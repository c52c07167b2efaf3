"""Contact-GraspNet width bins: edges, centres, width <-> bin index."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core.errors import FieldError, NonFiniteError, ShapeError, WidthError
from graspkit_contact_graspnet import (
    CGN_PUBLIC_OFFSET_BINS,
    bin_to_width,
    width_bin_centers,
    width_bin_edges,
    width_to_bin,
)


def test_default_bins_by_hand():
    # 10 equal bins over [0, 0.08]: width 0.008 m, edges k * 0.008, centres (k + 1/2) * 0.008
    np.testing.assert_allclose(width_bin_edges(), 0.008 * np.arange(11), atol=1e-17)
    np.testing.assert_allclose(
        width_bin_centers(), [0.004, 0.012, 0.02, 0.028, 0.036, 0.044, 0.052, 0.06, 0.068, 0.076], atol=1e-17
    )
    # another gripper / bin count: 4 bins over [0, 0.1] -> centres 0.0125, 0.0375, 0.0625, 0.0875
    np.testing.assert_allclose(width_bin_centers(4, 0.1), [0.0125, 0.0375, 0.0625, 0.0875], atol=1e-17)


def test_width_to_bin_edges_are_half_open_and_max_is_in_the_last_bin():
    # bin k is [e_k, e_{k+1}) on the float64 edges themselves; the upper edge (and up to a
    # relative 1e-6 above it) is in the last bin
    e = width_bin_edges()
    np.testing.assert_array_equal(width_to_bin(e), [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9])
    np.testing.assert_array_equal(width_to_bin(np.nextafter(e[1:], 0.0)), np.arange(10))
    w = np.array([0.0, 0.0079999, 0.0081, 0.04, 0.0719999, 0.0721, 0.08 * (1 + 5e-7)])
    np.testing.assert_array_equal(width_to_bin(w), [0, 0, 1, 5, 8, 9, 9])
    assert width_to_bin(w).dtype == np.int64


def test_centres_map_to_their_bin_and_back():
    k = np.arange(10)
    np.testing.assert_array_equal(width_to_bin(bin_to_width(k)), k)
    np.testing.assert_array_equal(width_to_bin(bin_to_width(k[:7], 7, 0.1), 7, 0.1), np.arange(7))


def test_batch_shapes_are_kept():
    w = np.full((2, 3), 0.05)
    assert width_to_bin(w).shape == (2, 3)
    assert bin_to_width(np.zeros((2, 3), dtype=np.int32)).shape == (2, 3)
    assert width_to_bin(np.float64(0.05)).shape == ()


def test_torch():
    w = torch.tensor([0.0, 0.0081, 0.08], dtype=torch.float32)
    idx = width_to_bin(w)
    assert isinstance(idx, torch.Tensor) and idx.dtype == torch.int64
    assert idx.tolist() == [0, 1, 9]
    back = bin_to_width(idx)
    assert isinstance(back, torch.Tensor) and back.dtype == torch.get_default_dtype()
    np.testing.assert_allclose(back.numpy(), [0.004, 0.012, 0.076], atol=1e-7)


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 0.08), st.integers(1, 20))
def test_quantisation_error_is_at_most_half_a_bin(w, n_bins):
    k = width_to_bin(np.array([w]), n_bins)
    assert 0 <= int(k[0]) < n_bins
    assert abs(float(bin_to_width(k, n_bins)[0]) - w) <= 0.08 / n_bins / 2 + 1e-15


def test_public_contact_graspnet_edges():
    # edges of the released model (config.yaml DATA.labels.offset_bins); centres by hand:
    # (0 + 0.00794435329) / 2 = 0.003972176645, ..., (0.0714991435 + 0.08) / 2 = 0.07574957175
    e = width_bin_edges(edges=CGN_PUBLIC_OFFSET_BINS)
    assert e.shape == (11,) and e[-1] == 0.08
    c = width_bin_centers(edges=CGN_PUBLIC_OFFSET_BINS)
    assert c[0] == pytest.approx(0.003972176645, abs=1e-15)
    assert c[-1] == pytest.approx(0.07574957175, abs=1e-15)
    # 0.0715 is just above the 9th edge 0.0714991435 -> last bin; 0.0714 -> bin 8
    np.testing.assert_array_equal(width_to_bin([0.0714, 0.0715, 0.08], edges=CGN_PUBLIC_OFFSET_BINS), [8, 9, 9])
    np.testing.assert_array_equal(width_to_bin(c, edges=CGN_PUBLIC_OFFSET_BINS), np.arange(10))


def test_bad_input():
    with pytest.raises(WidthError, match=r"outside .* at indices \[1\]"):
        width_to_bin(np.array([0.01, 0.0801]))
    with pytest.raises(WidthError, match=r"at indices \[0\]"):
        width_to_bin(np.array([-1e-9, 0.01]))
    with pytest.raises(NonFiniteError):
        width_to_bin(np.array([0.01, np.nan]))
    with pytest.raises(FieldError, match="outside"):
        bin_to_width(np.array([0, 10]))
    with pytest.raises(FieldError, match="outside"):
        bin_to_width(torch.tensor([-1]))
    with pytest.raises(FieldError, match="integers"):
        bin_to_width(np.array([1.0]))
    with pytest.raises(FieldError, match="integers"):
        bin_to_width(torch.tensor([True]))
    with pytest.raises(ShapeError):
        width_bin_edges(0)
    with pytest.raises(ShapeError):
        width_bin_edges(2.5)
    with pytest.raises(WidthError):
        width_bin_edges(10, 0.0)
    with pytest.raises(WidthError, match="increase strictly"):
        width_bin_edges(edges=[0.0, 0.05, 0.05, 0.08])
    with pytest.raises(WidthError, match="start at 0"):
        width_bin_edges(edges=[0.01, 0.08])
    with pytest.raises(ShapeError):
        width_bin_edges(edges=[0.0])

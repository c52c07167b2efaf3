"""graspkit.core.checks, graspkit.core.arrays and graspkit.core.errors: the one-line input
checks every public function uses, the array-backend helpers and the error hierarchy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspkit.core import errors
from graspkit.core.arrays import as_float_array, default_atol, eps_for, is_torch, namespace, to_numpy
from graspkit.core.checks import check_finite, check_rotation, check_same_length, check_shape, rotation_error
from graspkit.core.errors import NonFiniteError, NotARotationError, ShapeError, format_indices
from graspkit.core.se3 import random_rotmat


class TestCheckShape:
    @pytest.mark.parametrize(
        ("shape", "trailing", "batch_ndim"),
        [
            ((4, 4), (4, 4), None),
            ((2, 3, 4, 4), (4, 4), None),
            ((5,), (), 1),
            ((7, 2), (None, 2), None),
            ((3,), (3,), 0),
        ],
    )
    def test_accepts(self, shape, trailing, batch_ndim):
        check_shape(np.zeros(shape), trailing, "x", batch_ndim=batch_ndim)
        check_shape(torch.zeros(shape), trailing, "x", batch_ndim=batch_ndim)

    @pytest.mark.parametrize(
        ("shape", "trailing", "batch_ndim", "message"),
        [
            ((3, 3), (4, 4), None, r"T: expected shape \(\.\.\., 4, 4\), got \(3, 3\)"),
            ((4,), (4, 4), None, r"T: expected shape \(\.\.\., 4, 4\), got \(4,\)"),
            ((2, 4, 4), (4, 4), 0, r"T: expected shape \(4, 4\), got \(2, 4, 4\)"),
            ((4, 4), (4, 4), 1, r"T: expected shape \(N, 4, 4\), got \(4, 4\)"),
            ((5, 1), (), 1, r"T: expected shape \(N\), got \(5, 1\)"),
            ((5, 3), (None, 2), None, r"T: expected shape \(\.\.\., \*, 2\), got \(5, 3\)"),
            ((2, 3), (3,), 2, r"T: expected shape \(N, N, 3\), got \(2, 3\)"),
        ],
    )
    def test_rejects_with_message(self, shape, trailing, batch_ndim, message):
        with pytest.raises(ShapeError, match=message):
            check_shape(np.zeros(shape), trailing, "T", batch_ndim=batch_ndim)

    def test_non_array_has_empty_shape(self):
        with pytest.raises(ShapeError, match=r"got \(\)"):
            check_shape([1.0, 2.0, 3.0], (3,), "v")


class TestCheckFinite:
    @pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
    def test_reports_batch_rows(self, bad):
        x = np.zeros((6, 2, 3))
        x[1, 0, 2] = bad
        x[4, 1, 0] = bad
        with pytest.raises(NonFiniteError, match=r"pts: contains NaN or inf at batch indices \[1, 4\]"):
            check_finite(x, "pts")
        with pytest.raises(NonFiniteError, match=r"\[1, 4\]"):
            check_finite(torch.as_tensor(x), "pts")

    def test_vector_and_scalar(self):
        with pytest.raises(NonFiniteError, match=r"\[2\]"):
            check_finite(np.array([0.0, 1.0, np.nan]), "w")
        with pytest.raises(NonFiniteError, match="s: contains NaN"):
            check_finite(np.array(np.nan), "s")
        check_finite(np.zeros((3, 3)), "ok")
        check_finite(np.zeros((0, 3)), "empty")


class TestCheckRotation:
    def test_accepts_rotations(self):
        R = random_rotmat(10, np.random.default_rng(0))
        check_rotation(R, "R")
        check_rotation(torch.as_tensor(R), "R")
        check_rotation(R.astype(np.float32), "R")
        check_rotation(R.reshape(2, 5, 3, 3), "R")

    def test_reflection_and_scale_rejected_with_indices(self):
        R = random_rotmat(6, np.random.default_rng(1))
        R[2, :, 0] *= -1.0  # reflection: det -1
        R[5] *= 1.001  # scaled
        with pytest.raises(NotARotationError, match=r"R: rotation block is not orthonormal with det \+1 .* \[2, 5\]"):
            check_rotation(R, "R")

    def test_batch_indices_are_flat(self):
        R = random_rotmat(6, np.random.default_rng(2)).reshape(2, 3, 3, 3)
        R[1, 0] = np.diag([1.0, 1.0, -1.0])
        with pytest.raises(NotARotationError, match=r"at indices \[3\]"):
            check_rotation(R, "R")

    def test_default_tolerance_by_dtype(self):
        R = np.eye(3)
        R[0, 1] = 1e-6  # fine for float32 (tolerance 1e-4), too much for float64 (1e-8)
        check_rotation(R.astype(np.float32), "R")
        check_rotation(torch.as_tensor(R, dtype=torch.float32), "R")
        with pytest.raises(NotARotationError, match="tolerance 1e-08"):
            check_rotation(R, "R")
        check_rotation(R, "R", atol=1e-5)

    def test_shape(self):
        with pytest.raises(ShapeError, match="R: expected shape"):
            check_rotation(np.eye(4), "R")

    @pytest.mark.filterwarnings("ignore::RuntimeWarning")
    def test_nan_rejected(self):
        R = np.eye(3)
        R[1, 1] = np.nan
        with pytest.raises(NotARotationError, match=r"R: .* \[0\]"):
            check_rotation(R[None], "R")

    def test_rotation_error_values(self):
        assert rotation_error(np.eye(3)) == 0.0
        assert rotation_error(np.diag([1.0, 1.0, -1.0])) == pytest.approx(2.0)  # |det - 1| = 2
        assert rotation_error(2.0 * np.eye(3)) == pytest.approx(3.0 + 7.0)  # max|4I - I| + |8 - 1|
        assert rotation_error(np.zeros((4, 2, 3, 3))).shape == (4, 2)


class TestSameLength:
    def test_message(self):
        check_same_length("a", np.zeros(3), "b", np.zeros((3, 2)))
        with pytest.raises(ShapeError, match="b: has 2 entries but a has 3"):
            check_same_length("a", np.zeros(3), "b", np.zeros(2))


class TestFormatIndices:
    def test_mask_and_indices(self):
        assert format_indices(np.array([False, True, False, True])) == "[1, 3]"
        assert format_indices([4, 0]) == "[4, 0]"
        assert format_indices(np.zeros(3, dtype=bool)) == "[]"

    def test_limit(self):
        assert format_indices(np.ones(25, dtype=bool), limit=3) == "[0, 1, 2, ... (25 in all)]"
        assert format_indices(np.arange(10)) == "[0, 1, 2, 3, 4, 5, 6, 7, 8, 9]"


class TestArrayHelpers:
    def test_as_float_array_promotes_integers(self):
        assert as_float_array(np.arange(3)).dtype == np.float64
        assert as_float_array([1, 2]).dtype == np.float64
        assert as_float_array(np.zeros(2, dtype=np.float32)).dtype == np.float32
        assert as_float_array(torch.arange(3)).dtype == torch.get_default_dtype()
        t = torch.zeros(2, dtype=torch.float64)
        assert as_float_array(t) is t

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_like_torch(self, dtype):
        like = torch.zeros(1, dtype=dtype)
        out = as_float_array(np.array([1.5, 2.5]), like=like)
        assert isinstance(out, torch.Tensor) and out.dtype == dtype
        assert as_float_array(0.5, like=like).dtype == dtype
        assert as_float_array(torch.tensor([1, 2]), like=like).dtype == dtype

    def test_like_numpy(self):
        like = np.zeros(1, dtype=np.float32)
        out = as_float_array(torch.tensor([1.0, 2.0], dtype=torch.float64), like=like)
        assert isinstance(out, np.ndarray) and out.dtype == np.float32
        np.testing.assert_array_equal(out, [1.0, 2.0])
        assert as_float_array([1, 2], like=like).dtype == np.float32

    def test_to_numpy_detaches(self):
        t = torch.ones(3, requires_grad=True) * 2
        n = to_numpy(t)
        assert isinstance(n, np.ndarray)
        np.testing.assert_array_equal(n, [2.0, 2.0, 2.0])
        assert to_numpy([1, 2]).tolist() == [1, 2]

    def test_namespace_and_is_torch(self):
        assert is_torch(torch.zeros(1)) and not is_torch(np.zeros(1))
        assert namespace(np.zeros(1), None).__name__.endswith("numpy")
        with pytest.raises(TypeError):
            namespace(np.zeros(1), torch.zeros(1))

    def test_tolerances(self):
        assert default_atol(np.zeros(1, np.float32)) == 1e-4
        assert default_atol(torch.zeros(1, dtype=torch.float32)) == 1e-4
        assert default_atol(np.zeros(1)) == 1e-8
        assert default_atol(torch.zeros(1, dtype=torch.float64)) == 1e-8
        assert eps_for(np.zeros(1, np.float32)) == float(np.finfo(np.float32).eps)


class TestErrorHierarchy:
    @pytest.mark.parametrize(
        "cls",
        [
            errors.ShapeError,
            errors.NonFiniteError,
            errors.NotARotationError,
            errors.WidthError,
            errors.FrameError,
            errors.ContextError,
            errors.FieldError,
            errors.UnrepresentableGraspError,
            errors.DegenerateGraspError,
            errors.InfeasibleAngleError,
            errors.ConfigError,
            errors.ParameterError,
        ],
    )
    def test_validation_errors_are_value_errors(self, cls):
        assert issubclass(cls, errors.GraspkitError) and issubclass(cls, ValueError)

    def test_config_error_is_a_parameter_error(self):
        assert issubclass(errors.ConfigError, errors.ParameterError)
        assert str(errors.ParameterError("x: bad")) == "x: bad"

    def test_plugin_errors(self):
        for cls in (errors.DuplicateComponentError, errors.PluginLoadError, errors.UnknownComponentError):
            assert issubclass(cls, errors.PluginError) and issubclass(cls, errors.GraspkitError)
        assert issubclass(errors.UnknownComponentError, KeyError)
        assert str(errors.UnknownComponentError("no 'x'; known: a, b")) == "no 'x'; known: a, b"  # not repr()-quoted
        assert str(errors.UnknownComponentError()) == ""

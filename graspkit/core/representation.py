"""The `Representation` protocol: codecs between a canonical `GraspSet` and named fields.

A representation declares its fields (:class:`FieldSpec`: name, per-grasp shape, units,
frame) and implements

    ``encode(grasps, context) -> dict[str, array]`` and
    ``decode(fields, context) -> GraspSet``.

Field arrays are batched ``(N, *spec.shape)``; numpy or torch, float32 or float64.
``context`` (:class:`CodecContext`) carries what a codec may need: the camera
intrinsics, ``T_base_from_cam``, the platform normal (base frame) and the gripper.

Frames used by field specs:
    ``"camera"`` OpenCV camera frame; ``"base"`` robot/world frame with z up;
    ``"pixel"`` image coordinates ``(u, v)``; ``"none"`` frame-free scalars.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np

from graspkit.core import se3
from graspkit.core.arrays import Array, as_float_array, is_torch, namespace, to_numpy
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import check_finite, check_pose, check_shape
from graspkit.core.errors import ContextError, FieldError, FrameError, InputTypeError, ShapeError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.roles import FIELD_ROLES

FieldFrame = Literal["camera", "base", "pixel", "none"]
Fields = dict[str, Array]


@dataclass(frozen=True)
class FieldSpec:
    """One field of a representation.

    Attributes:
        name: key in the field dictionary.
        shape: per-grasp shape (``()`` scalar, ``(3,)`` vector, ``(2,)`` pixel).
        units: ``"m"``, ``"rad"``, ``"px"``, ``"1"`` (unit vector / dimensionless).
        frame: the frame the field is expressed in (see module docstring).
        description: one line for humans.
        role: what the field *is* for the components of a pipeline, one of
            :data:`graspkit.core.roles.FIELD_ROLES` (``"keypoint"``, ``"closing_direction"``,
            ``"depth"``, ``"width"``, ``"angle"``) or ``None``. Components cover fields by role, so
            a pipeline never needs a representation's field names.
    """

    name: str
    shape: tuple[int, ...]
    units: str
    frame: FieldFrame
    description: str = ""
    role: str | None = None

    def __post_init__(self) -> None:
        if self.role is not None and self.role not in FIELD_ROLES:
            raise FieldError(f"FieldSpec {self.name!r}: unknown role {self.role!r}; valid roles: {sorted(FIELD_ROLES)}")


@dataclass(frozen=True)
class CodecContext:
    """What codecs need besides the grasps / fields.

    Attributes:
        intrinsics: camera intrinsics (for pixel fields).
        T_base_from_cam: ``(4, 4)`` camera pose in the base frame (numpy or torch).
        platform_normal: ``(3,)`` unit normal of the support plane, base frame; default ``+z``.
        gripper: the gripper; default Franka Panda.
        angle_policy: what the MonoGraspNet decoder does with an infeasible angle:
            ``"clamp"`` (to the nearest feasible value) or ``"raise"``.
    """

    intrinsics: CameraIntrinsics | None = None
    T_base_from_cam: Array | None = None
    platform_normal: Array = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    gripper: ParallelJawGripper = field(default_factory=ParallelJawGripper.panda)
    angle_policy: Literal["clamp", "raise"] = "clamp"

    def __post_init__(self) -> None:
        if self.intrinsics is not None and not isinstance(self.intrinsics, CameraIntrinsics):
            raise InputTypeError(
                f"intrinsics: expected a CameraIntrinsics or None, got {type(self.intrinsics).__name__}"
            )
        if not isinstance(self.gripper, ParallelJawGripper):
            raise InputTypeError(f"gripper: expected a ParallelJawGripper, got {type(self.gripper).__name__}")
        if self.T_base_from_cam is not None:
            T = as_float_array(self.T_base_from_cam, name="T_base_from_cam")
            check_pose(T, "T_base_from_cam", batch_ndim=0)
            object.__setattr__(self, "T_base_from_cam", T)
        n = as_float_array(self.platform_normal, name="platform_normal")
        check_shape(n, (3,), "platform_normal", batch_ndim=0)
        check_finite(n, "platform_normal")
        if abs(float(se3.vector_norm(n)) - 1.0) > 1e-6:
            raise ShapeError(f"platform_normal: must be a unit vector, got norm {float(se3.vector_norm(n)):.6g}")
        object.__setattr__(self, "platform_normal", n)
        if self.angle_policy not in ("clamp", "raise"):
            raise ContextError(f"angle_policy: expected 'clamp' or 'raise', got {self.angle_policy!r}")

    def require_intrinsics(self, who: str) -> CameraIntrinsics:
        if self.intrinsics is None:
            raise ContextError(f"{who}: needs camera intrinsics in the CodecContext")
        return self.intrinsics

    def T_base_from_cam_like(self, like: Array, who: str) -> Array:
        """``T_base_from_cam`` in ``like``'s backend/dtype/device (raises if absent)."""
        if self.T_base_from_cam is None:
            raise ContextError(f"{who}: needs T_base_from_cam in the CodecContext")
        return as_float_array(self.T_base_from_cam, like=like)

    def platform_normal_like(self, like: Array) -> Array:
        return as_float_array(self.platform_normal, like=like)

    def T_between(self, target: str, source: str, who: str) -> np.ndarray:
        """``(4, 4)`` float64 numpy ``T_target_from_source`` between the ``"camera"`` and ``"base"``
        frames (identity when they are equal; a constant: no gradient flows into it).

        Raises:
            FrameError: a frame other than ``"camera"`` / ``"base"``.
            ContextError: the frames differ and ``T_base_from_cam`` is absent.
        """
        for f in (target, source):
            if f not in ("camera", "base"):
                raise FrameError(f"{who}: cannot express grasps in frame {source!r} in the {target!r} frame")
        if target == source:
            return np.eye(4)
        if self.T_base_from_cam is None:
            raise ContextError(f"{who}: needs T_base_from_cam in the CodecContext")
        T = np.asarray(to_numpy(self.T_base_from_cam), dtype=np.float64)
        return T if (target, source) == ("base", "camera") else to_numpy(se3.pose_inverse(T))

    def platform_normal_in(self, frame: str, who: str) -> np.ndarray:
        """``(3,)`` float64 numpy platform normal expressed in ``"base"`` or ``"camera"``."""
        n = np.asarray(to_numpy(self.platform_normal), dtype=np.float64)
        return self.T_between(frame, "base", who)[:3, :3] @ n

    def grasps_in(self, grasps: GraspSet, frame: str, who: str) -> GraspSet:
        """Express ``grasps`` in ``"camera"`` or ``"base"`` using ``T_base_from_cam``."""
        if grasps.frame == frame:
            return grasps
        pair = (grasps.frame, frame)
        if pair == ("camera", "base"):
            return grasps.transformed(self.T_base_from_cam_like(grasps.poses, who), "base")
        if pair == ("base", "camera"):
            T = self.T_base_from_cam_like(grasps.poses, who)
            return grasps.transformed(se3.pose_inverse(T), "camera")
        raise FrameError(f"{who}: cannot express grasps in frame {grasps.frame!r} in the {frame!r} frame")


@runtime_checkable
class Representation(Protocol):
    """A grasp representation codec (see module docstring)."""

    name: str
    fields: tuple[FieldSpec, ...]
    output_frame: str

    def encode(self, grasps: GraspSet, context: CodecContext) -> Fields:
        """``N`` grasps -> ``{name: (N, *spec.shape)}`` (raises on grasps it cannot write)."""
        ...

    def decode(self, fields: Mapping[str, Array], context: CodecContext) -> GraspSet:
        """``{name: (N, *spec.shape)}`` -> ``N`` grasps in ``output_frame`` (raises on degenerate fields)."""
        ...

    def representable_mask(self, grasps: GraspSet, context: CodecContext) -> Array:
        """``(N,)`` bool: the grasps :meth:`encode` accepts (filter instead of catching errors)."""
        ...

    def degenerate_mask(self, fields: Mapping[str, Array], context: CodecContext) -> Array:
        """``(N,)`` bool: the field rows :meth:`decode` would refuse as degenerate."""
        ...


class BaseRepresentation:
    """Convenience base: field validation shared by every codec.

    Subclasses set ``name``, ``fields`` and ``output_frame`` and implement ``encode``/``decode``.
    """

    name: ClassVar[str]
    fields: ClassVar[tuple[FieldSpec, ...]]
    output_frame: ClassVar[str]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        # every codec's encode/decode/representable_mask refuses a wrong argument type with a named
        # error before its body runs (a dict for a GraspSet, None for a CodecContext)
        super().__init_subclass__(**kwargs)
        for method in ("encode", "decode", "representable_mask"):
            if method in cls.__dict__:
                setattr(cls, method, _typed_codec_method(cls.__dict__[method], method))

    @property
    def field_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def check_fields(self, fields: Mapping[str, Array]) -> tuple[Fields, int]:
        """Validate a field dict: every declared field present, no unknown ones, shapes
        ``(N, *spec.shape)`` with one common ``N``, finite values; converted to one float backend.

        Returns:
            (fields as float arrays of the first field's backend, N)
        """
        if not isinstance(fields, Mapping):
            raise FieldError(f"{self.name}: fields must be a mapping of name -> array, got {type(fields).__name__}")
        missing = [n for n in self.field_names if n not in fields]
        unknown = [k for k in fields if k not in self.field_names]
        if missing or unknown:
            raise FieldError(
                f"{self.name}: fields must be exactly {list(self.field_names)}; missing {missing}, unknown {unknown}"
            )
        first = as_float_array(fields[self.fields[0].name])
        kinds = {n: is_torch(fields[n]) for n in self.field_names}
        if len(set(kinds.values())) > 1:
            torch_ones = sorted(n for n, t in kinds.items() if t)
            raise FieldError(
                f"{self.name}: fields mix torch tensors {torch_ones} with other arrays; pass one backend "
                "(converting silently would drop autograd history)"
            )
        out: Fields = {}
        n = None
        for spec in self.fields:
            arr = as_float_array(fields[spec.name], like=first)
            check_shape(arr, spec.shape, f"{self.name}.{spec.name}", batch_ndim=1)
            if n is None:
                n = int(arr.shape[0])
            elif int(arr.shape[0]) != n:
                raise ShapeError(f"{self.name}.{spec.name}: has {arr.shape[0]} grasps, {self.fields[0].name} has {n}")
            check_finite(arr, f"{self.name}.{spec.name}")
            out[spec.name] = arr
        assert n is not None
        return out, n

    def representable_mask(self, grasps: GraspSet, context: CodecContext) -> Array:
        """``(N,)`` bool: which grasps :meth:`encode` accepts. The default (every grasp) is right
        for codecs without restrictions; codecs that refuse some grasps (e.g. upward approaches)
        override it, so callers can filter explicitly instead of catching errors."""
        xp = namespace(grasps.widths)
        return xp.ones(
            grasps.widths.shape, dtype=xp.bool, **({"device": grasps.widths.device} if is_torch(grasps.widths) else {})
        )

    def degenerate_mask(self, fields: Mapping[str, Array], context: CodecContext) -> Array:
        """``(N,)`` bool: which field rows :meth:`decode` refuses as degenerate. The default (none)
        is right for codecs whose every valid field row decodes; codecs with degenerate cases
        (e.g. MonoGraspNet's closing axis parallel to the platform normal) override it, so a
        pipeline can drop and count those rows before decoding. Validates the fields."""
        checked, n = self.check_fields(fields)
        first = checked[self.fields[0].name]
        xp = namespace(first)
        return xp.zeros((n,), dtype=xp.bool, **({"device": first.device} if is_torch(first) else {}))

    def check_unit(self, v: Array, label: str, tol: float = 1e-3) -> None:
        """Require ``(N, 3)`` vectors of unit length within ``tol`` (a relative tolerance that
        admits float32 network output after normalisation)."""
        self.check_unit_norms(se3.vector_norm(v), label, tol)

    def check_unit_norms(self, norms: Array, label: str, tol: float = 1e-3) -> None:
        """:meth:`check_unit` for norms ``(N,)`` the caller has computed already (a fused decode
        kernel computes them anyway); the same error."""
        xp = namespace(norms)
        bad = xp.abs(norms - 1.0) > tol
        if bool(xp.any(bad)):
            from graspkit.core.arrays import to_numpy
            from graspkit.core.errors import format_indices

            raise FieldError(
                f"{self.name}.{label}: not a unit vector (|norm-1| > {tol}) at {format_indices(to_numpy(bad))}"
            )

    def __repr__(self) -> str:
        return f"<Representation {self.name}: {', '.join(self.field_names)} -> {self.output_frame}>"


def convert(
    fields: Mapping[str, Array],
    source: Representation,
    target: Representation,
    context: CodecContext,
) -> Fields:
    """Re-express ``fields`` of ``source`` in ``target`` through the canonical GraspSet:
    ``target.encode(source.decode(fields))``."""
    return target.encode(source.decode(fields, context), context)


def representation_summary(rep: Representation) -> list[dict[str, Any]]:
    """Field table of a representation as plain dicts (for CLIs and docs)."""
    return [
        {"name": f.name, "shape": f.shape, "units": f.units, "frame": f.frame, "description": f.description}
        for f in rep.fields
    ]


class GraspsTypeError(InputTypeError, FieldError):
    """A codec's ``grasps`` argument is not a :class:`GraspSet` (also a :class:`FieldError`, what
    codecs raised for it before the shared check)."""


def _typed_codec_method(fn: Any, method: str) -> Any:
    """``fn`` (a codec's ``encode``/``decode``/``representable_mask``) with its grasps argument
    and its context checked for type first."""
    import functools

    if getattr(fn, "_graspkit_typed", False):
        return fn

    import inspect

    params = list(inspect.signature(fn).parameters)[1:3]  # (grasps | fields, context)

    @functools.wraps(fn)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        who = f"{getattr(self, 'name', type(self).__name__)}.{method}"
        given = dict(zip(params, args)) | {k: v for k, v in kwargs.items() if k in params}
        if len(params) == 2 and len(given) == 2:
            first, context = given[params[0]], given[params[1]]
            # decode's fields are checked by check_fields (a FieldError naming the type)
            if method != "decode" and not isinstance(first, GraspSet):
                raise GraspsTypeError(f"{who}: {params[0]}: expected a GraspSet, got {type(first).__name__}")
            if not isinstance(context, CodecContext):
                raise InputTypeError(f"{who}: {params[1]}: expected a CodecContext, got {type(context).__name__}")
        return fn(self, *args, **kwargs)

    wrapper._graspkit_typed = True  # type: ignore[attr-defined]
    return wrapper

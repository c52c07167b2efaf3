"""SE(3) helpers on batched homogeneous matrices.

Conventions:
    * A pose is a ``(..., 4, 4)`` homogeneous matrix ``T_target_from_source`` that maps
      points from the *source* frame into the *target* frame: ``p_t = R p_s + t``.
    * Rotations are ``(..., 3, 3)`` matrices whose *columns* are the source frame's
      axes written in the target frame.
    * Units: metres and radians.
    * Quaternions are **WXYZ** (scalar first, as MuJoCo's ``xquat``; roma and scipy use XYZW):
      ``q = (w, x, y, z)`` with ``w = cos(theta / 2)`` and ``(x, y, z) = sin(theta / 2) axis``;
      :func:`rotmat_to_quat_wxyz` returns the representative with ``w >= 0``.
    * All functions accept numpy arrays or torch tensors (float32/float64) with any
      number of leading batch dimensions and are differentiable under torch.
"""

from __future__ import annotations

from graspkit.core.arrays import Array, as_float_array, namespace, to_numpy
from graspkit.core.checks import check_shape
from graspkit.core.errors import FrameError, NotARotationError, ShapeError, format_indices


def _eye_like(x: Array, n: int) -> Array:
    return namespace(x).eye(n, dtype=x.dtype, **_dev(x))


def vector_norm(v: Array, axis: int = -1, keepdims: bool = False) -> Array:
    """Euclidean norm along ``axis``."""
    xp = namespace(v)
    return xp.linalg.vector_norm(v, axis=axis, keepdims=keepdims)


def normalize(v: Array, eps: float = 0.0) -> Array:
    """``v / |v|`` along the last axis. ``eps`` is added to the norm (0 keeps gradients exact;
    callers check for zero vectors themselves)."""
    return v / (vector_norm(v, keepdims=True) + eps)


def cross(a: Array, b: Array) -> Array:
    """Right-handed cross product of ``(..., 3)`` vectors (broadcasting)."""
    xp = namespace(a, b)
    if tuple(a.shape) != tuple(b.shape):
        a, b = xp.broadcast_arrays(a, b)
    return xp.linalg.cross(a, b)


def dot(a: Array, b: Array) -> Array:
    """Inner product along the last axis: ``(..., n), (..., n) -> (...)``."""
    xp = namespace(a, b)
    return xp.sum(a * b, axis=-1)


def rotmat_from_columns(x: Array, y: Array, z: Array) -> Array:
    """``(..., 3)`` column vectors -> ``(..., 3, 3)`` matrix ``[x | y | z]``."""
    xp = namespace(x, y, z)
    return xp.stack([x, y, z], axis=-1)


def pose_from_rotmat_translation(R: Array, t: Array) -> Array:
    """Assemble ``(..., 4, 4)`` poses from ``R (..., 3, 3)`` and ``t (..., 3)``."""
    check_shape(R, (3, 3), "R")
    check_shape(t, (3,), "t")
    if tuple(R.shape[:-2]) != tuple(t.shape[:-1]):
        raise ShapeError(f"t: batch shape {tuple(t.shape[:-1])} does not match R's {tuple(R.shape[:-2])}")
    xp = namespace(R, t)
    top = xp.concat([R, t[..., :, None]], axis=-1)
    bottom = xp.zeros((*top.shape[:-2], 1, 4), dtype=R.dtype, **_dev(R))
    bottom = bottom + xp.asarray([0.0, 0.0, 0.0, 1.0], dtype=R.dtype, **_dev(R))
    return xp.concat([top, bottom], axis=-2)


def _dev(x: Array) -> dict:
    from graspkit.core.arrays import is_torch

    return {"device": x.device} if is_torch(x) else {}


def pose_rotation(T: Array) -> Array:
    """Rotation block ``(..., 3, 3)`` of poses ``(..., 4, 4)``."""
    return T[..., :3, :3]


def pose_translation(T: Array) -> Array:
    """Translation ``(..., 3)`` of poses ``(..., 4, 4)``."""
    return T[..., :3, 3]


def pose_inverse(T: Array) -> Array:
    """Inverse of rigid transforms: ``T_b_from_a -> T_a_from_b`` (uses ``R^T``, exact for SE(3))."""
    check_shape(T, (4, 4), "T")
    xp = namespace(T)
    Rt = xp.matrix_transpose(T[..., :3, :3])
    t = -xp.matmul(Rt, T[..., :3, 3:4])[..., 0]
    return pose_from_rotmat_translation(Rt, t)


def pose_compose(T_a_from_b: Array, T_b_from_c: Array) -> Array:
    """``T_a_from_c = T_a_from_b @ T_b_from_c`` with broadcasting of batch dims."""
    xp = namespace(T_a_from_b, T_b_from_c)
    return xp.matmul(T_a_from_b, T_b_from_c)


def transform_points(T_target_from_source: Array, points: Array) -> Array:
    """Map ``(..., 3)`` points with ``(..., 4, 4)`` poses (broadcast): ``R p + t``."""
    check_shape(T_target_from_source, (4, 4), "T_target_from_source")
    check_shape(points, (3,), "points")
    xp = namespace(T_target_from_source, points)
    R = T_target_from_source[..., :3, :3]
    t = T_target_from_source[..., :3, 3]
    return xp.matmul(R, points[..., :, None])[..., 0] + t


def transform_directions(T_target_from_source: Array, directions: Array) -> Array:
    """Rotate ``(..., 3)`` free vectors (no translation) with ``(..., 4, 4)`` poses."""
    check_shape(T_target_from_source, (4, 4), "T_target_from_source")
    check_shape(directions, (3,), "directions")
    xp = namespace(T_target_from_source, directions)
    return xp.matmul(T_target_from_source[..., :3, :3], directions[..., :, None])[..., 0]


def rotmat_from_axis_angle(axis: Array, angle: Array) -> Array:
    """Rodrigues' formula: rotation by ``angle (...)`` radians about unit ``axis (..., 3)``
    (right-hand rule)."""
    axis = as_float_array(axis)
    check_shape(axis, (3,), "axis")
    xp = namespace(axis)
    angle = as_float_array(angle, like=axis)
    norm = vector_norm(axis, keepdims=True)
    degenerate = ~(to_numpy(norm[..., 0]) > 0)  # zero (or NaN) length: no rotation axis
    if degenerate.any():
        raise NotARotationError(f"axis: zero-length rotation axis at indices {format_indices(degenerate.reshape(-1))}")
    k = axis / norm
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    zero = xp.zeros_like(kx)
    Kx = xp.stack(
        [
            xp.stack([zero, -kz, ky], axis=-1),
            xp.stack([kz, zero, -kx], axis=-1),
            xp.stack([-ky, kx, zero], axis=-1),
        ],
        axis=-2,
    )
    s = xp.sin(angle)[..., None, None]
    c = xp.cos(angle)[..., None, None]
    return _eye_like(axis, 3) + s * Kx + (1.0 - c) * xp.matmul(Kx, Kx)


def rotmat_geodesic_angle(R_a: Array, R_b: Array) -> Array:
    """Angle ``(...)`` in radians, in ``[0, pi]``, of the relative rotation ``R_a^T R_b``.

    Computed as ``atan2(|axis part|, cos part)``, accurate near 0 and near pi (unlike
    ``acos((tr - 1) / 2)``, which loses half the digits near 0).
    """
    xp = namespace(R_a, R_b)
    rel = xp.matmul(xp.matrix_transpose(R_a), R_b)
    c = (rel[..., 0, 0] + rel[..., 1, 1] + rel[..., 2, 2] - 1.0) / 2.0
    w = xp.stack(
        [rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0], rel[..., 1, 0] - rel[..., 0, 1]], axis=-1
    )
    s = vector_norm(w) / 2.0
    return xp.atan2(s, c)


def quat_wxyz_to_rotmat(q: Array) -> Array:
    """Rotation matrices of WXYZ quaternions (scalar first).

    Args:
        q: ``(..., 4)`` quaternions ``(w, x, y, z)``; normalised here, so any non-zero scale is
            accepted. ``q`` and ``-q`` give the same rotation.

    Returns:
        ``(..., 3, 3)`` rotations, same namespace and dtype as ``q``.

    Example:
        >>> import numpy as np
        >>> R = quat_wxyz_to_rotmat(np.array([np.sqrt(0.5), 0, 0, np.sqrt(0.5)]))  # +90 deg about z
        >>> bool(np.allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]))
        True
    """
    check_shape(q, (4,), "q")
    xp = namespace(q)
    q = q / xp.linalg.vector_norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        xp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        xp.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        xp.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ]
    return xp.stack(rows, axis=-2)


def rotmat_to_quat_wxyz(R: Array) -> Array:
    """WXYZ unit quaternions (scalar first) of rotation matrices, with ``w >= 0``.

    Shepperd's method: of the four algebraically equal expressions, the one with the largest
    pivot (``4w^2, 4x^2, 4y^2`` or ``4z^2``) is used, which is accurate for every rotation including
    half turns. The sign is fixed so that ``w >= 0`` (for ``w == 0``, the sign the pivot gives).

    Args:
        R: ``(..., 3, 3)`` proper rotations (not checked here; see
            :func:`graspkit.core.checks.check_rotation`).

    Returns:
        ``(..., 4)`` unit quaternions ``(w, x, y, z)``, same namespace and dtype as ``R``.

    Example:
        >>> import numpy as np
        >>> rotmat_to_quat_wxyz(np.diag([1.0, -1.0, -1.0])).tolist()  # half turn about x
        [0.0, 1.0, 0.0, 0.0]
    """
    check_shape(R, (3, 3), "R")
    xp = namespace(R)
    r00, r01, r02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    r10, r11, r12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    r20, r21, r22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    pivots = xp.stack([1 + r00 + r11 + r22, 1 + r00 - r11 - r22, 1 - r00 + r11 - r22, 1 - r00 - r11 + r22], axis=-1)
    # Candidate k equals 4 * q_k * q (norm 2 sqrt(pivot_k)); normalising it gives +-q.
    cands = xp.stack(
        [
            xp.stack([pivots[..., 0], r21 - r12, r02 - r20, r10 - r01], axis=-1),
            xp.stack([r21 - r12, pivots[..., 1], r01 + r10, r02 + r20], axis=-1),
            xp.stack([r02 - r20, r01 + r10, pivots[..., 2], r12 + r21], axis=-1),
            xp.stack([r10 - r01, r02 + r20, r12 + r21, pivots[..., 3]], axis=-1),
        ],
        axis=-2,
    )
    best = xp.argmax(pivots, axis=-1)
    mask = xp.arange(4, **_dev(R)) == best[..., None]
    v = xp.sum(xp.where(mask[..., None], cands, xp.zeros_like(cands)), axis=-2)
    q = v / xp.linalg.vector_norm(v, axis=-1, keepdims=True)
    return xp.where(q[..., 0:1] < 0, -q, q)


def random_rotmat(n: int, rng) -> Array:
    """``(n, 3, 3)`` float64 numpy rotations, uniform on SO(3), from a ``numpy.random.Generator``:
    :func:`quat_wxyz_to_rotmat` of ``n`` normal ``(n, 4)`` draws (a normalised isotropic Gaussian
    is uniform on the unit 3-sphere)."""
    return quat_wxyz_to_rotmat(rng.normal(size=(n, 4)))


def look_at(eye: Array, target: Array, up: Array = (0.0, 0.0, 1.0)) -> Array:
    """``(4, 4)`` float64 ``T_world_from_cam`` of an OpenCV camera (x right, y down, z forward)
    at ``eye`` looking at ``target``; ``up`` is the world's up direction (must not be parallel
    to the viewing direction)."""
    import numpy as np

    eye = np.asarray(eye, dtype=np.float64)
    fwd = np.asarray(target, dtype=np.float64) - eye
    dist = np.linalg.norm(fwd)
    if not dist > 1e-12:
        raise FrameError("look_at: eye and target coincide, no viewing direction")
    fwd /= dist
    right = np.cross(fwd, np.asarray(up, dtype=np.float64))
    n = np.linalg.norm(right)
    if n < 1e-9:
        raise FrameError("look_at: viewing direction is parallel to 'up'")
    right /= n
    down = np.cross(fwd, right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, down, fwd, eye
    return T

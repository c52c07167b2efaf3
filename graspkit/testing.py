"""Test and benchmark utilities: reproducible random grasps, a standard camera set-up and
synthetic on-disk scenes.

Like ``numpy.testing``: public, imported only by tests, benchmarks and examples.
The hypothesis strategy :func:`tabletop_grasp_sets` imports hypothesis lazily; the scene builders
(:func:`synthetic_scene_data`, :func:`synthetic_view`) import the data layer lazily, so importing
this module stays as light as the math core.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import ParameterError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import CodecContext

if TYPE_CHECKING:  # pragma: no cover
    from graspkit.data import format as fmt


def tabletop_context(
    *,
    eye: tuple[float, float, float] = (0.0, -0.45, 0.55),
    target: tuple[float, float, float] = (0.0, 0.0, 0.0),
    width: int = 320,
    height: int = 240,
    fov_y_deg: float = 50.0,
    gripper: ParallelJawGripper | None = None,
    **kwargs: Any,
) -> CodecContext:
    """A camera above a table (base frame z up, table plane z = 0) looking at ``target``."""
    return CodecContext(
        intrinsics=CameraIntrinsics.from_fov(width, height, fov_y_deg),
        T_base_from_cam=se3.look_at(eye, target),
        gripper=gripper or ParallelJawGripper.panda(),
        **kwargs,
    )


def random_tabletop_grasps(
    n: int,
    rng: np.random.Generator,
    context: CodecContext,
    *,
    frame: str = "base",
    min_down: float = 0.05,
    min_tilt: float = 0.05,
    center_radius: float = 0.12,
) -> GraspSet:
    """``n`` random grasps on a table in front of ``context``'s camera.

    Every grasp is representable by all three built-in codecs: its contact centre lies
    within ``center_radius`` of the base origin (0.02..0.15 m above the table), it
    approaches downwards (``approach . n <= -min_down``), its closing axis is at least
    ``min_tilt`` (``1 - |x . n|``) away from the platform normal, its visible contact P1
    is in front of the camera, and widths lie in ``[0.1, 0.95] * max_width``.

    Args:
        n: number of grasps.
        rng: numpy Generator.
        context: provides the gripper, platform normal and ``T_base_from_cam``.
        frame: ``"base"`` or ``"camera"``.
    Returns:
        float64 numpy GraspSet.
    """
    g = context.gripper
    up = np.asarray(context.platform_normal, dtype=np.float64)
    out_R = []
    need = n
    while need > 0:
        m = max(2 * need, 16)
        R = se3.random_rotmat(m, rng)
        ok = (R[:, :, 2] @ up <= -min_down) & (1.0 - np.abs(R[:, :, 0] @ up) >= min_tilt)
        out_R.append(R[ok][:need])
        need -= int(min(ok.sum(), need))
    R = np.concatenate(out_R)[:n]
    c = rng.uniform(-center_radius, center_radius, size=(n, 3))
    c[:, 2] = rng.uniform(0.02, 0.15, size=n)
    widths = rng.uniform(0.1, 0.95, size=n) * g.max_width
    t = c - g.contact_depth * R[:, :, 2]
    grasps = GraspSet(
        poses=se3.pose_from_rotmat_translation(R, t),
        widths=widths,
        frame="base",
        scores=rng.uniform(size=n),
        gripper=g,
    )
    grasps = replace(grasps, contacts=grasps.contact_points())
    if frame == "camera":
        return context.grasps_in(grasps, "camera", "random_tabletop_grasps")
    return grasps


def tabletop_grasp_sets(n_max: int = 8, frame: str = "base"):
    """Hypothesis strategy of float64 GraspSets (1..``n_max`` grasps, in ``frame``) drawn by
    :func:`random_tabletop_grasps` for :func:`tabletop_context` from a shrinkable seed."""
    from hypothesis import strategies as st

    ctx = tabletop_context()

    def build(args):
        seed, n = args
        return random_tabletop_grasps(n, np.random.default_rng(seed), ctx, frame=frame)

    return st.tuples(st.integers(0, 2**32 - 1), st.integers(1, n_max)).map(build)


# --------------------------------------------------------------------------- synthetic scenes
_SYNTHETIC_EYES = ((0.0, -0.45, 0.55), (0.35, -0.3, 0.5), (-0.3, -0.35, 0.6))
"""Camera positions (base frame, m) of the views of :func:`synthetic_scene_data`, in turn."""


def assert_codec_paths_agree(rep: Any, grasps: GraspSet, context: CodecContext, *, atol: float = 1e-12) -> None:
    """Assert that every evaluation path of a fused codec gives the same result on ``grasps``.

    Checks (float64): ``encode`` / ``decode`` with ``validate=False`` equal the validated
    results exactly; torch CPU without autograd (cache-blocked) equals torch under autograd
    (whole-array) and numpy within ``atol``; the decoded set passes full ``GraspSet``
    validation. Run it with a small ``graspkit.core.fused.BLOCK`` (``monkeypatch``) so that
    a few grasps span several blocks and a partial last block.

    Args:
        rep: a codec whose ``encode`` / ``decode`` take ``validate=``.
        grasps: float64 numpy grasps that ``rep`` can encode.
        context: the codec context.
        atol: tolerance between backends / evaluation forms.
    """
    import torch

    fields = rep.encode(grasps, context)
    trusted = rep.encode(grasps, context, validate=False)
    assert sorted(fields) == sorted(trusted)
    for k in fields:
        np.testing.assert_array_equal(trusted[k], fields[k], err_msg=f"encode {k}: trusted != validated")
    back = rep.decode(fields, context)
    fast = rep.decode(fields, context, validate=False)
    for attr in ("poses", "widths", "contacts"):
        np.testing.assert_array_equal(getattr(fast, attr), getattr(back, attr), err_msg=f"decode {attr}")
    # the decoded set is valid although decode skips re-validating it
    GraspSet(poses=back.poses, widths=back.widths, frame=back.frame, contacts=back.contacts, gripper=back.gripper)

    tf = {k: torch.as_tensor(v) for k, v in fields.items()}
    blocked = rep.decode(tf, context)
    leaves = {k: v.clone().requires_grad_(True) for k, v in tf.items()}
    whole = rep.decode(leaves, context)
    for attr in ("poses", "contacts"):
        b, w = getattr(blocked, attr), getattr(whole, attr).detach()
        np.testing.assert_allclose(b.numpy(), w.numpy(), rtol=0, atol=atol, err_msg=f"torch blocked vs whole {attr}")
        np.testing.assert_allclose(b.numpy(), getattr(back, attr), rtol=0, atol=atol, err_msg=f"torch vs numpy {attr}")
    tg = grasps.torch()
    enc_blocked = rep.encode(tg, context)
    enc_whole = rep.encode(replace(tg, poses=tg.poses.clone().requires_grad_(True)), context)
    for k in fields:
        np.testing.assert_allclose(enc_blocked[k].numpy(), fields[k], rtol=0, atol=atol, err_msg=f"torch encode {k}")
        np.testing.assert_allclose(enc_whole[k].detach().numpy(), fields[k], rtol=0, atol=atol, err_msg=f"whole {k}")


def assert_codec_out_buffers(rep: Any, grasps: GraspSet, context: CodecContext) -> None:
    """Assert that a fused codec's ``out=`` buffers give the default path's results, in the
    caller's arrays, and that bad buffers are refused with typed errors.

    Checks, numpy and torch CPU (float64), validated and trusted: ``decode(fields, out=(poses,
    contacts))`` returns a set holding those very arrays, equal to ``decode(fields)``;
    ``encode(grasps, out={...})`` fills the given arrays with ``encode(grasps)``'s fields; a
    buffer of the wrong shape is a ``ShapeError``, of the wrong dtype, backend or arity an
    ``InputTypeError``.

    Args:
        rep: a codec whose ``encode`` / ``decode`` take ``validate=`` and ``out=``.
        grasps: float64 numpy grasps that ``rep`` can encode.
        context: the codec context.
    """
    import pytest
    import torch

    from graspkit.core.errors import InputTypeError, ShapeError

    n = len(grasps)
    for backend in ("numpy", "torch"):
        g = grasps if backend == "numpy" else grasps.torch()
        xp_empty = np.empty if backend == "numpy" else (lambda s: torch.empty(s, dtype=torch.float64))
        for validate in (True, False):
            fields = rep.encode(g, context, validate=validate)
            bufs = {k: xp_empty(tuple(v.shape)) for k, v in fields.items()}
            got = rep.encode(g, context, validate=validate, out=bufs)
            for k, v in fields.items():
                assert got[k] is bufs[k], f"{backend} encode {k}: not the out= buffer"
                np.testing.assert_array_equal(np.asarray(got[k]), np.asarray(v), err_msg=f"{backend} encode {k}")
            want = rep.decode(fields, context, validate=validate)
            poses, contacts = xp_empty((n, 4, 4)), xp_empty((n, 2, 3))
            back = rep.decode(fields, context, validate=validate, out=(poses, contacts))
            assert back.poses is poses and back.contacts is contacts, f"{backend} decode: not the out= buffers"
            for attr in ("poses", "widths", "contacts"):
                np.testing.assert_array_equal(
                    np.asarray(getattr(back, attr)), np.asarray(getattr(want, attr)), err_msg=f"{backend} {attr}"
                )
        fields = rep.encode(g, context)
        with pytest.raises(ShapeError, match=r"out\[0\] \(poses\)"):
            rep.decode(fields, context, out=(xp_empty((n + 1, 4, 4)), xp_empty((n, 2, 3))))
        with pytest.raises(InputTypeError, match="dtype"):
            wrong = np.empty((n, 2, 3), np.float32) if backend == "numpy" else torch.empty((n, 2, 3))
            rep.decode(fields, context, out=(xp_empty((n, 4, 4)), wrong))
        with pytest.raises(InputTypeError, match="expected a tuple of 2"):
            rep.decode(fields, context, out=(xp_empty((n, 4, 4)),))
        other = torch.empty((n, 4, 4), dtype=torch.float64) if backend == "numpy" else np.empty((n, 4, 4))
        with pytest.raises(InputTypeError, match="like the inputs"):
            rep.decode(fields, context, out=(other, xp_empty((n, 2, 3))))
        bufs = {k: xp_empty(tuple(v.shape)) for k, v in fields.items()}
        name = next(iter(bufs))
        with pytest.raises(InputTypeError, match="exactly the fields"):
            rep.encode(g, context, out={k: v for k, v in bufs.items() if k != name})
        bufs[name] = xp_empty((n + 2, *tuple(fields[name].shape[1:])))
        with pytest.raises(ShapeError, match=name):
            rep.encode(g, context, out=bufs)


def _box_object(name: str, material: str, split: str, extents, xy, yaw: float) -> fmt.PlacedObject:
    """A box standing on the table (object frame at its bottom-face centre), rotated by ``yaw``."""
    import trimesh

    from graspkit.data import format as fmt
    from graspkit.data.objects import ObjectModel

    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation((0.0, 0.0, extents[2] / 2.0))
    model = ObjectModel(
        name=name,
        family="box",
        material=material,
        split=split,
        mesh=mesh,
        params={"extents": [float(e) for e in extents]},
        color=(0.8, 0.2, 0.1),
    )
    R = se3.rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(yaw))
    return fmt.PlacedObject(model=model, T_world_from_obj=se3.pose_from_rotmat_translation(R, np.array([*xy, 0.0])))


def synthetic_view(
    rng: np.random.Generator,
    intrinsics: CameraIntrinsics,
    T_world_from_cam: np.ndarray,
    grasps: fmt.SceneGrasps,
    objects: Sequence[fmt.PlacedObject],
    gripper: ParallelJawGripper,
) -> fmt.ViewData:
    """One view of a synthetic scene, by analytic ray casting (no renderer).

    Depth and normals are those of the table plane ``z = 0`` within ``|x|, |y| <= 0.4`` m (nothing
    elsewhere); each object is a 5 x 5 instance square around the projection of a point 3 cm above
    its origin; RGB and the sensor depth (10 % dropout, 1 mm noise) are random. Keypoints are the
    pixels of the visible contact ``P1`` (the contact nearer the camera; fingers swapped where
    needed) of a random ~85 % of the grasps that project inside the image, always including the
    first two; keypoint 0 is marked invalid and keypoint 1 valid.

    Args:
        rng: randomness of the images and of the keypoint subset.
        intrinsics: the camera.
        T_world_from_cam: ``(4, 4)`` OpenCV camera pose in the world (base) frame.
        grasps: the scene's grasps (world frame).
        objects: the placed objects (only their poses are used).
        gripper: gripper of the grasps.

    Returns:
        A :class:`graspkit.data.format.ViewData` that :func:`graspkit.data.format.write_scene` accepts.

    Raises:
        ParameterError: fewer than two grasps project inside the image.
    """
    from graspkit.data import format as fmt

    H, W = intrinsics.height, intrinsics.width
    rays = intrinsics.pixel_rays()
    R, eye = T_world_from_cam[:3, :3], T_world_from_cam[:3, 3]
    d_world = rays @ R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -eye[2] / d_world[..., 2]
    hit = eye + t[..., None] * d_world
    valid = (d_world[..., 2] < 0) & (np.abs(hit[..., 0]) <= 0.4) & (np.abs(hit[..., 1]) <= 0.4)
    depth = np.where(valid, t, 0.0).astype(np.float32)
    normals = np.where(valid[..., None], R.T @ np.array([0.0, 0.0, 1.0]), 0.0).astype(np.float32)
    sensor = np.where(rng.uniform(size=depth.shape) < 0.1, 0.0, depth + rng.normal(0, 1e-3, depth.shape) * valid)
    instance = np.where(valid, 0, -1).astype(np.int16)
    T_cam_from_world = se3.pose_inverse(T_world_from_cam)
    for k, obj in enumerate(objects):
        c = se3.transform_points(T_cam_from_world, obj.T_world_from_obj[:3, 3] + [0, 0, 0.03])
        cu, cv = np.round(intrinsics.project(c)).astype(int)
        instance[max(cv - 2, 0) : cv + 3, max(cu - 2, 0) : cu + 3] = k + 1
    rgb = rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)

    poses_cam = T_cam_from_world @ grasps.poses
    contacts = gripper.contact_points(poses_cam, grasps.widths)
    swap = contacts[:, 1, 2] < contacts[:, 0, 2]  # make P1 the contact nearer to the camera
    poses_cam[swap] = poses_cam[swap] @ np.diag([-1.0, -1.0, 1.0, 1.0])
    p1 = gripper.contact_points(poses_cam, grasps.widths)[:, 0]
    pixels = intrinsics.project(p1)
    keep = intrinsics.contains(pixels) & (rng.uniform(size=len(grasps)) < 0.85)
    keep[:2] = intrinsics.contains(pixels[:2])
    idx = np.flatnonzero(keep)
    if idx.size < 2:
        raise ParameterError(f"synthetic_view: only {idx.size} keypoints inside the image, need at least two")
    distance = rng.uniform(0.0, 0.01, size=idx.size)
    valid_kp = distance < 0.007
    valid_kp[0], valid_kp[1] = False, True
    keypoints = fmt.ViewKeypoints.from_arrays(
        pixels=pixels[idx],
        grasp_index=idx,
        poses_cam=poses_cam[idx],
        widths=grasps.widths[idx],
        distance=distance,
        valid=valid_kp,
    )
    return fmt.ViewData(
        T_world_from_cam=T_world_from_cam,
        rgb=rgb,
        depth=depth,
        normals=normals,
        sensor_depth=sensor.astype(np.float32),
        instance=instance,
        keypoints=keypoints,
    )


def synthetic_scene_data(
    seed: int = 0,
    *,
    height: int = 48,
    width: int = 64,
    n_views: int = 2,
    n_objects: int = 1,
    layout: str = "single",
    object_split: str = "familiar",
    style_split: str = "seen",
    n_grasps: int = 10,
    materials: tuple[str, ...] = ("normal", "reflective", "transparent"),
) -> fmt.SceneData:
    """A small, valid synthetic scene for :func:`graspkit.data.format.write_scene`, in milliseconds.

    ``n_objects`` boxes (materials cycling through ``materials``) on a table, ``n_grasps`` grasps
    from :func:`random_tabletop_grasps` (object ``k % n_objects``, ~70 % collision-free) and
    ``n_views`` views from :func:`synthetic_view` of a :func:`tabletop_context` camera of
    ``width x height`` pixels placed in turn at three eye positions. Everything is a function of
    ``seed``.
    """
    from graspkit.data import format as fmt

    rng = np.random.default_rng(seed)
    ctx = tabletop_context(width=width, height=height)
    objects = [
        _box_object(
            f"box_{k:04d}",
            materials[k % len(materials)],
            object_split,
            (0.05, 0.04, 0.1 - 0.01 * k),
            (0.1 * k - 0.05, 0.02 * k),
            0.3 * k,
        )
        for k in range(n_objects)
    ]
    gs = random_tabletop_grasps(n_grasps, rng, ctx)
    grasps = fmt.SceneGrasps.from_grasp_set(
        gs, object_index=np.arange(n_grasps) % n_objects, collision_free=rng.uniform(size=n_grasps) < 0.7
    )
    eyes = _SYNTHETIC_EYES
    views = [
        synthetic_view(
            rng, ctx.intrinsics, se3.look_at(eyes[i % len(eyes)], (0.0, 0.0, 0.0)), grasps, objects, ctx.gripper
        )
        for i in range(n_views)
    ]
    return fmt.SceneData(
        seed=seed,
        object_split=object_split,
        style=fmt.StyleInfo(name="wood_01", split=style_split),
        layout=layout,
        intrinsics=ctx.intrinsics,
        objects=objects,
        grasps=grasps,
        views=views,
        gripper=ctx.gripper,
        render={"spp": 16, "variant": "scalar_rgb", "max_depth": 8},
        generator_config={"n_views": n_views, "seed": seed},
    )

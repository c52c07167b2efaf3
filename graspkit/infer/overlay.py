"""2D overlay of predicted grasps on the input image (PIL).

What is drawn, per grasp (best score last, so on top):
    * the **contact line** ``P1 -> P2`` (the projected contacts, :attr:`GraspSet.contacts` when the
      set has them, else from the poses and widths);
    * the **approach stub**: from ``C - stub_length * approach`` to the contact-baseline centre
      ``C`` (the direction the hand comes from, towards the object);
    * the **keypoint dot** at the detector's keypoint (given) or at the projected ``P1``;
    all in the grasp's score colour (:func:`score_colors`: red 0 -> yellow 0.5 -> green 1, on the
    absolute ``[0, 1]`` scale, so colours compare across images); the dot has a white rim.

Below the image a legend strip shows the colour bar (0 .. 1), the number of grasps and the best
score, and how many grasps were not drawn because a point lies behind the camera (``z <= 0``).

Pixel convention (:class:`~graspkit.core.camera.CameraIntrinsics`): pixel ``(u, v)`` of the input
is drawn at ``((u + 0.5) * scale - 0.5, (v + 0.5) * scale - 0.5)`` of the (nearest-neighbour)
upscaled image, whose top ``H * scale`` rows are the image; the overlay is
``(H * scale + legend_height, W * scale)``.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from graspkit.core import se3
from graspkit.core.arrays import to_numpy
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import FieldError, FrameError, ShapeError
from graspkit.core.grasps import GraspSet
from graspkit.io import atomic_write_bytes

__all__ = ["LEGEND_HEIGHT", "draw_grasp_overlay", "project_grasp_lines", "save_overlay", "score_colors"]

LEGEND_HEIGHT = 28
"""Height of the legend strip below the image, pixels."""


def score_colors(scores: Any) -> np.ndarray:
    """``(N, 3)`` uint8 RGB of scores on the absolute scale: red (0) -> yellow (0.5) -> green (1).

    ``r = 255 * min(1, 2 (1 - s))``, ``g = 255 * min(1, 2 s)``, ``b = 0`` for ``s`` clipped to
    ``[0, 1]`` (the clip only affects the colour).
    """
    s = np.clip(np.asarray(to_numpy(scores), dtype=np.float64), 0.0, 1.0)
    r = np.minimum(1.0, 2.0 * (1.0 - s))
    g = np.minimum(1.0, 2.0 * s)
    return np.round(np.stack([r, g, np.zeros_like(s)], axis=-1) * 255.0).astype(np.uint8)


def project_grasp_lines(
    grasps: GraspSet,
    intrinsics: CameraIntrinsics,
    *,
    T_cam_from_frame: Any = None,
    stub_length: float = 0.03,
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of the drawn points of every grasp and whether all of them lie in front of the camera.

    Args:
        grasps: ``N`` grasps in any frame.
        intrinsics: the image's camera.
        T_cam_from_frame: ``(4, 4)`` from the grasps' frame to the camera (not needed for
            ``frame == "camera"``).
        stub_length: length of the approach stub, metres.

    Returns:
        ``pixels (N, 4, 2)`` float64 ``(u, v)`` of ``[P1, P2, C, C - stub_length * approach]`` and
        ``in_front (N,)`` bool (every one of the four points has camera ``z > 0``).

    Raises:
        FrameError: grasps not in the camera frame and no ``T_cam_from_frame``.
    """
    g = grasps.numpy()
    if g.frame == "camera":
        T = np.eye(4)
    elif T_cam_from_frame is None:
        raise FrameError(f"project_grasp_lines: grasps are in frame {g.frame!r}; pass T_cam_from_frame")
    else:
        T = np.asarray(to_numpy(T_cam_from_frame), dtype=np.float64)
    contacts = g.contacts if g.contacts is not None else g.contact_points()
    contacts = np.asarray(contacts, dtype=np.float64)
    approach = np.asarray(g.approach, dtype=np.float64)
    centre = contacts.mean(axis=1)
    points = np.concatenate([contacts, centre[:, None], (centre - stub_length * approach)[:, None]], axis=1)
    cam = se3.transform_points(T, points) if len(g) else points
    uv = np.zeros((len(g), 4, 2))
    in_front = np.all(cam[..., 2] > 0, axis=1) if len(g) else np.zeros(0, dtype=bool)
    if in_front.any():
        uv[in_front] = intrinsics.project(cam[in_front])
    return uv, in_front


def _font() -> Any:
    return ImageFont.load_default()


def draw_grasp_overlay(
    rgb: Any,
    grasps: GraspSet,
    intrinsics: CameraIntrinsics,
    *,
    T_cam_from_frame: Any = None,
    keypoints: Any = None,
    scale: int = 1,
    line_width: int | None = None,
    stub_length: float = 0.03,
    title: str | None = None,
) -> Image.Image:
    """The overlay image (module docstring).

    Args:
        rgb: ``(H, W, 3)`` uint8 image matching ``intrinsics`` (``H = height``, ``W = width``).
        grasps: ``N >= 0`` grasps (scored or not: unscored ones are drawn in the colour of 1).
        intrinsics: camera of the image.
        T_cam_from_frame: transform from the grasps' frame to the camera (e.g. ``T_cam_from_base``).
        keypoints: optional ``(N, 2)`` pixels ``(u, v)`` of the dots (the detections); default the
            projected ``P1``.
        scale: integer upscaling of the image (nearest neighbour) before drawing.
        line_width: line width in output pixels (default ``max(1, scale)``).
        stub_length: approach stub length, metres.
        title: optional text before the legend's counts.

    Returns:
        RGB :class:`PIL.Image.Image` of size ``(W * scale, H * scale + LEGEND_HEIGHT)``.

    Raises:
        ShapeError: image or keypoints of the wrong shape. FieldError: image not uint8, bad scale.
        FrameError: see :func:`project_grasp_lines`.
    """
    img = np.asarray(to_numpy(rgb))
    H, W = intrinsics.height, intrinsics.width
    if img.shape != (H, W, 3):
        raise ShapeError(f"rgb: expected shape ({H}, {W}, 3) (the intrinsics' image size), got {img.shape}")
    if img.dtype != np.uint8:
        raise FieldError(f"rgb: expected uint8, got {img.dtype}")
    if isinstance(scale, bool) or not isinstance(scale, int) or scale < 1:
        raise FieldError(f"scale: expected an integer >= 1, got {scale!r}")
    n = len(grasps)
    uv, in_front = project_grasp_lines(grasps, intrinsics, T_cam_from_frame=T_cam_from_frame, stub_length=stub_length)
    if keypoints is not None:
        kp = np.asarray(to_numpy(keypoints), dtype=np.float64)
        if kp.shape != (n, 2):
            raise ShapeError(f"keypoints: expected shape ({n}, 2), got {kp.shape}")
        dots = kp
    else:
        dots = uv[:, 0]
    scores = np.ones(n) if grasps.scores is None else np.asarray(to_numpy(grasps.scores), dtype=np.float64)
    colors = score_colors(scores)

    canvas = Image.new("RGB", (W * scale, H * scale + LEGEND_HEIGHT), (0, 0, 0))
    canvas.paste(Image.fromarray(img, "RGB").resize((W * scale, H * scale), Image.NEAREST), (0, 0))
    draw = ImageDraw.Draw(canvas)
    lw = max(1, scale) if line_width is None else int(line_width)
    r = max(2, scale)

    def px(p: np.ndarray) -> tuple[float, float]:
        return ((p[0] + 0.5) * scale - 0.5, (p[1] + 0.5) * scale - 0.5)

    for i in np.argsort(scores, kind="stable"):  # best drawn last (on top)
        if not in_front[i]:
            continue
        c = tuple(int(x) for x in colors[i])
        p1, p2, centre, back = (px(p) for p in uv[i])
        draw.line([back, centre], fill=c, width=lw)
        draw.line([p1, p2], fill=c, width=lw)
        d = px(dots[i])
        draw.ellipse([d[0] - r, d[1] - r, d[0] + r, d[1] + r], fill=c, outline=(255, 255, 255))

    # legend: colour bar 0..1 and counts
    y0 = H * scale
    bar_w = min(64, max(16, W * scale // 4))
    ramp = score_colors(np.linspace(0.0, 1.0, bar_w))
    bar = np.broadcast_to(ramp[None], (8, bar_w, 3))
    canvas.paste(Image.fromarray(np.ascontiguousarray(bar), "RGB"), (4, y0 + 4))
    font = _font()
    draw.text((4, y0 + 14), "0", fill=(255, 255, 255), font=font)
    draw.text((4 + bar_w - 6, y0 + 14), "1", fill=(255, 255, 255), font=font)
    hidden = int(n - in_front.sum())
    text = f"{n} grasps"
    if n and grasps.scores is not None:
        text += f", best {scores.max():.2f}"
    if hidden:
        text += f", {hidden} behind camera (not drawn)"
    if title:
        text = f"{title}: {text}"
    draw.text((bar_w + 12, y0 + 8), text, fill=(255, 255, 255), font=font)
    return canvas


def save_overlay(path: str | os.PathLike, image: Image.Image) -> Path:
    """Write ``image`` as a PNG atomically."""
    buf = io.BytesIO()
    image.save(buf, format="PNG")
    return atomic_write_bytes(path, buf.getvalue())

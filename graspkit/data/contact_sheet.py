"""A contact sheet of one scene view: six labelled panels in one image, for eyeballing a dataset.

Layout (each panel ``W x H`` under a ``LABEL_HEIGHT``-pixel label strip; sheet ``3 W x 2 (H + LABEL_HEIGHT)``)::

    RGB            | GT depth (colour-mapped, range printed) | normals ((n + 1) / 2)
    sensor depth   | RGB + keypoints and contact lines         | instance ids

* Depth panels map ``[d_min, d_max]`` of the *GT* depth's valid pixels through a viridis-like
  colour ramp (near = dark blue, far = yellow), so GT and sensor depth are comparable; pixels
  without a value (GT 0, sensor dropout 0) are black.
* Normals: ``(n + 1) / 2`` as RGB; pixels without a normal are black.
* Keypoints: each keypoint's grasp contact line ``P1 -> P2`` (projected with the intrinsics) and
  a dot at the labelled keypoint pixel, coloured by the object's material class
  (:data:`MATERIAL_COLORS`); invalid keypoints are grey.
* Instance: -1 (nothing) black, 0 (table) dark grey, objects in distinct colours.

Run ``python -m graspkit.data.contact_sheet SCENE_DIR OUT.png [--view N]``.
"""

from __future__ import annotations

import argparse
import io
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from graspkit.core.errors import ConfigError
from graspkit.data.format import MATERIAL_CLASSES, Scene, View, load_scene
from graspkit.io import atomic_write_bytes

__all__ = ["LABEL_HEIGHT", "MATERIAL_COLORS", "contact_sheet", "save_contact_sheet"]

LABEL_HEIGHT = 14
"""Height in pixels of the label strip above each panel."""

MATERIAL_COLORS: dict[str, tuple[int, int, int]] = {
    "normal": (40, 220, 40),
    "reflective": (255, 150, 0),
    "transparent": (0, 200, 255),
}
"""Keypoint colour per material class."""

INVALID_COLOR = (150, 150, 150)

_RAMP = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], dtype=np.float64)
_INSTANCE_PALETTE = np.array(
    [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240),
     (240, 50, 230), (210, 245, 60), (250, 190, 212), (0, 128, 128), (170, 110, 40)],
    dtype=np.uint8,
)  # fmt: skip


def _colormap(depth: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``(H, W)`` depth -> ``(H, W, 3)`` uint8 via the ramp on ``[lo, hi]``; ``depth <= 0`` black."""
    t = np.clip((depth - lo) / max(hi - lo, 1e-12), 0.0, 1.0) * (len(_RAMP) - 1)
    i = np.minimum(np.floor(t).astype(np.int64), len(_RAMP) - 2)
    f = (t - i)[..., None]
    rgb = _RAMP[i] * (1.0 - f) + _RAMP[i + 1] * f
    rgb[depth <= 0] = 0.0
    return np.round(rgb).astype(np.uint8)


def _normals_rgb(normals: np.ndarray) -> np.ndarray:
    rgb = np.round((np.clip(normals, -1.0, 1.0) + 1.0) * 0.5 * 255.0).astype(np.uint8)
    rgb[~np.any(normals != 0, axis=-1)] = 0
    return rgb


def _instance_rgb(instance: np.ndarray) -> np.ndarray:
    rgb = np.zeros((*instance.shape, 3), dtype=np.uint8)
    rgb[instance == 0] = (70, 70, 70)
    obj = instance > 0
    rgb[obj] = _INSTANCE_PALETTE[(instance[obj].astype(np.int64) - 1) % len(_INSTANCE_PALETTE)]
    return rgb


def _keypoint_panel(view: View, radius: int) -> tuple[Image.Image, str]:
    panel = Image.fromarray(view.rgb, mode="RGB")
    draw = ImageDraw.Draw(panel)
    kp = view.keypoints
    contacts = view.gripper.contact_points(kp.poses_cam, kp.widths)  # (K, 2, 3) camera frame
    z = contacts[..., 2]
    in_front = (z > 0).all(axis=1)
    uv = np.zeros((*contacts.shape[:-1], 2))
    if in_front.any():
        uv[in_front] = view.intrinsics.project(contacts[in_front])
    colors = [
        MATERIAL_COLORS[MATERIAL_CLASSES[m]] if ok else INVALID_COLOR
        for m, ok in zip(view.material_index.tolist(), kp.valid.tolist())
    ]
    for k in np.flatnonzero(in_front):
        (u1, v1), (u2, v2) = uv[k]
        draw.line([(u1, v1), (u2, v2)], fill=colors[k], width=1)
    # invalid keypoints first (hollow), valid ones on top (filled; black rim from radius 2 on)
    order = np.concatenate([np.flatnonzero(~kp.valid), np.flatnonzero(kp.valid)])
    for k in order.tolist():
        u, v = kp.pixels[k].tolist()
        box = [u - radius, v - radius, u + radius, v + radius]
        if kp.valid[k]:
            draw.ellipse(box, fill=colors[k], outline=(0, 0, 0) if radius >= 2 else colors[k])
        else:
            draw.ellipse(box, outline=colors[k])
    n_invalid = int((~kp.valid).sum())
    label = f"keypoints {len(kp)} ({n_invalid} invalid) green normal, orange reflective, cyan glass"
    behind = int((~in_front).sum())
    if behind:
        label += f"; {behind} lines behind camera"
    return panel, label


def contact_sheet(scene_or_path: Scene | str | os.PathLike, view: int = 0, *, keypoint_radius: int = 2) -> Image.Image:
    """Render the contact sheet of ``view`` of a scene (see the module docstring for the layout).

    Args:
        scene_or_path: a loaded :class:`Scene` or a scene folder (loaded with ``verify=True``).
        view: view index.
        keypoint_radius: radius in pixels of the keypoint dots, ``>= 0``.

    Returns:
        An RGB ``PIL.Image.Image`` of size ``(3 W, 2 (H + LABEL_HEIGHT))``.

    Raises:
        ConfigError: negative ``keypoint_radius``.
        IndexError: no such view.
        SceneFormatError: the scene's files are missing or invalid.
    """
    if isinstance(keypoint_radius, bool) or not isinstance(keypoint_radius, int) or keypoint_radius < 0:
        raise ConfigError(f"contact_sheet: keypoint_radius must be an int >= 0, got {keypoint_radius!r}")
    scene = scene_or_path if isinstance(scene_or_path, Scene) else load_scene(scene_or_path)
    v = scene.view(view)
    H, W = v.depth.shape

    valid = v.depth > 0
    if valid.any():
        lo, hi = float(v.depth[valid].min()), float(v.depth[valid].max())
    else:
        lo, hi = 0.0, 1.0
    dropout = float((v.sensor_depth[valid] <= 0).mean()) * 100.0 if valid.any() else 0.0
    kp_panel, kp_label = _keypoint_panel(v, keypoint_radius)
    panels: Sequence[tuple[Image.Image, str]] = [
        (Image.fromarray(v.rgb, mode="RGB"), f"RGB, {scene.path.name}, view {view}"),
        (Image.fromarray(_colormap(v.depth, lo, hi), mode="RGB"), f"GT depth {lo:.3f}-{hi:.3f} m"),
        (Image.fromarray(_normals_rgb(v.normals), mode="RGB"), "normals (n+1)/2, camera frame"),
        (
            Image.fromarray(_colormap(v.sensor_depth, lo, hi), mode="RGB"),
            f"sensor depth (GT range), {dropout:.1f}% dropouts (black)",
        ),
        (kp_panel, kp_label),
        (Image.fromarray(_instance_rgb(v.instance), mode="RGB"), f"instance ({len(scene.manifest.objects)} objects)"),
    ]
    sheet = Image.new("RGB", (3 * W, 2 * (H + LABEL_HEIGHT)), (30, 30, 30))
    font = ImageFont.load_default()
    for n, (panel, label) in enumerate(panels):
        x0, y0 = (n % 3) * W, (n // 3) * (H + LABEL_HEIGHT)
        sheet.paste(panel, (x0, y0 + LABEL_HEIGHT))
        # clip the label to its own strip
        strip = Image.new("RGB", (W, LABEL_HEIGHT), (30, 30, 30))
        ImageDraw.Draw(strip).text((2, 1), label, fill=(235, 235, 235), font=font)
        sheet.paste(strip, (x0, y0))
    return sheet


def save_contact_sheet(
    path_in: Scene | str | os.PathLike, png_out: str | os.PathLike, view: int = 0, *, keypoint_radius: int = 2
) -> Path:
    """Write :func:`contact_sheet` of ``path_in`` as a PNG, atomically; returns ``png_out``."""
    buf = io.BytesIO()
    contact_sheet(path_in, view, keypoint_radius=keypoint_radius).save(buf, format="PNG")
    return atomic_write_bytes(png_out, buf.getvalue())


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m graspkit.data.contact_sheet", description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="scene folder (scene_XXXXXX)")
    parser.add_argument("out", help="PNG to write")
    parser.add_argument("--view", type=int, default=0)
    parser.add_argument("--keypoint-radius", type=int, default=2)
    args = parser.parse_args(argv)
    path = save_contact_sheet(args.scene, args.out, args.view, keypoint_radius=args.keypoint_radius)
    print(path)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

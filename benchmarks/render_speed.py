"""Render speed of :func:`graspkit.render.render` on a table + 4 objects (one glass, one metal).

Usage::

    .venv/bin/python benchmarks/render_speed.py [--threads 1] [--frames 3] [--spp 32] [--width 320 --height 240]

Prints wall-clock and process CPU seconds per frame (medians) and wall-clock frames per second
for the full call (path-traced RGB plus the two
ground-truth geometry passes), for the geometry passes alone (:func:`render_geometry`) and for
the simulated sensor depth. ``--threads`` sets Dr.Jit's thread pool, which Mitsuba's scalar
variants use to render image blocks in parallel (1 = one core). On a loaded machine the wall
time exceeds the CPU time; with one thread the CPU time is the single-core cost.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import trimesh

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.render import RenderObject, get_style, render, render_geometry, simulate_sensor_depth


def benchmark_scene() -> list[RenderObject]:
    """A sphere (plastic), a box (metal), a cylinder (glass) and a capsule (plastic)."""

    def at(x: float, y: float, z: float) -> np.ndarray:
        return se3.pose_from_rotmat_translation(np.eye(3), np.array([x, y, z]))

    return [
        RenderObject(trimesh.creation.icosphere(3, 0.04), at(0.0, -0.05, 0.04), "normal", (0.8, 0.2, 0.2)),
        RenderObject(trimesh.creation.box((0.05, 0.05, 0.08)), at(0.1, 0.05, 0.04), "reflective", (1.0, 1.0, 1.0)),
        RenderObject(trimesh.creation.cylinder(0.03, 0.1, sections=48), at(-0.1, 0.05, 0.05), "transparent", (1, 1, 1)),
        RenderObject(trimesh.creation.capsule(0.06, 0.025), at(0.0, 0.12, 0.055), "normal", (0.2, 0.5, 0.8)),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--frames", type=int, default=3)
    parser.add_argument("--spp", type=int, default=32)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--style", default="studio_grey")
    parser.add_argument("--variant", default="scalar_rgb")
    args = parser.parse_args()

    import drjit as dr
    import mitsuba as mi

    mi.set_variant(args.variant)
    dr.set_thread_count(args.threads)
    K = CameraIntrinsics.from_fov(args.width, args.height, 45.0)
    T = se3.look_at([0.25, -0.45, 0.45], [0.0, 0.0, 0.03])
    objects, style = benchmark_scene(), get_style(args.style)
    render(objects, K.scaled(0.1), T, style, spp=1, variant=args.variant)  # warm-up (imports, plugin loading)

    def timed(fn) -> tuple[float, float]:
        wall, cpu = [], []
        for frame in range(args.frames):
            start, start_cpu = time.perf_counter(), time.process_time()
            fn(frame)
            wall.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
        return float(np.median(wall)), float(np.median(cpu))

    t_full = timed(lambda s: render(objects, K, T, style, spp=args.spp, seed=s, variant=args.variant))
    t_geom = timed(lambda s: render_geometry(objects, K, T, variant=args.variant))
    geometry = render_geometry(objects, K, T, variant=args.variant)
    t_sensor = timed(lambda s: simulate_sensor_depth(geometry, seed=s))

    print(
        f"mitsuba {mi.__version__} variant={args.variant} threads={dr.thread_count()} "
        f"image={args.height}x{args.width} spp={args.spp} style={args.style} frames={args.frames} (median)"
    )
    for label, (wall, cpu) in (
        ("render (rgb + geometry)", t_full),
        ("render_geometry only", t_geom),
        ("simulate_sensor_depth", t_sensor),
    ):
        print(f"{label:24s}: {wall:7.3f} s/frame wall ({1.0 / wall:7.3f} frames/s), {cpu:7.3f} s/frame CPU")


if __name__ == "__main__":
    main()

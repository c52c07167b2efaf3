"""``graspkit roundtrip``: the bundled sample grasp set through every registered codec.

For each representation R it measures, against the canonical grasps g,

* round trip: ``R.decode(R.encode(g))`` vs ``g`` (translation m, rotation deg, width m; strict,
  i.e. *not* modulo the finger swap: every codec keeps P1 as the canonical P1);
* conversion: for each ordered pair (A, B) ``B.decode(convert(A.encode(g), A, B))`` vs ``g``;
* encode/decode throughput of the vectorised codec on this set.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from graspkit.config.schema import RoundtripConfig
from graspkit.core import CameraIntrinsics, CodecContext, GraspSet, ParallelJawGripper, convert, grasp_pose_errors
from graspkit.core.arrays import to_numpy
from graspkit.core.errors import GraspkitError
from graspkit.registry import get_registry

SAMPLE_ASSET = "sample_grasps.npz"


def sample_path() -> Path:
    return Path(str(resources.files("graspkit") / "assets" / SAMPLE_ASSET))


def make_sample(path: str | Path | None = None, n: int = 512, seed: int = 0) -> Path:
    """Write the bundled sample: ``n`` tabletop grasps (base frame) and the camera that sees them."""
    from graspkit.io import atomic_save_npz
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    ctx = tabletop_context()
    g = random_tabletop_grasps(n, np.random.default_rng(seed), ctx, frame="base")
    cam = ctx.intrinsics
    assert cam is not None
    return atomic_save_npz(
        path or sample_path(),
        poses=g.poses,
        widths=g.widths,
        scores=g.scores,
        K=cam.K,
        image_size=np.array([cam.width, cam.height]),
        T_base_from_cam=ctx.T_base_from_cam,
        platform_normal=ctx.platform_normal,
    )


def load_sample(path: str | Path | None = None, *, angle_policy: str = "clamp") -> tuple[GraspSet, CodecContext]:
    """The sample grasp set (base frame) and its codec context."""
    p = Path(path) if path is not None else sample_path()
    try:
        with np.load(p) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise GraspkitError(f"cannot read sample grasp file {p}: {exc}") from exc
    missing = {"poses", "widths", "K", "image_size", "T_base_from_cam", "platform_normal"} - set(data)
    if missing:
        raise GraspkitError(f"sample grasp file {p} lacks arrays {sorted(missing)}")
    w, h = (int(v) for v in data["image_size"])
    gripper = ParallelJawGripper.panda()
    ctx = CodecContext(
        intrinsics=CameraIntrinsics.from_K(data["K"], w, h),
        T_base_from_cam=data["T_base_from_cam"],
        platform_normal=data["platform_normal"],
        gripper=gripper,
        angle_policy=angle_policy,  # type: ignore[arg-type]
    )
    grasps = GraspSet(data["poses"], data["widths"], "base", scores=data.get("scores"), gripper=gripper)
    return grasps, ctx


@dataclass
class ErrorStats:
    translation_m: float
    rotation_deg: float
    width_m: float

    @classmethod
    def between(cls, a: GraspSet, b: GraspSet) -> ErrorStats:
        dt, dr, dw = grasp_pose_errors(a.numpy(), b.numpy(), symmetric=False)
        return cls(float(np.max(dt)), float(np.rad2deg(np.max(dr))), float(np.max(dw)))


def _cast(grasps: GraspSet, backend: str, dtype: str) -> GraspSet:
    if backend == "torch":
        import torch

        return grasps.torch(dtype=getattr(torch, dtype))
    return GraspSet(
        to_numpy(grasps.poses).astype(dtype),
        to_numpy(grasps.widths).astype(dtype),
        grasps.frame,
        gripper=grasps.gripper,
    )


def run_roundtrip(cfg: RoundtripConfig) -> dict[str, Any]:
    """Measure round trips and cross conversions; returns a JSON-able result dict."""
    reg = get_registry()
    if cfg.sample == "bundled":
        grasps, ctx = load_sample(angle_policy=cfg.angle_policy)
    elif cfg.sample == "random":
        from graspkit.testing import random_tabletop_grasps, tabletop_context

        ctx = tabletop_context(angle_policy=cfg.angle_policy)
        grasps = random_tabletop_grasps(cfg.n_grasps, np.random.default_rng(cfg.seed), ctx)
    else:
        grasps, ctx = load_sample(cfg.sample, angle_policy=cfg.angle_policy)
    g = _cast(grasps, cfg.backend, cfg.dtype)
    names = cfg.selected_names()
    reps = {
        n: (
            cfg.representation.build("representation")
            if n == cfg.representation.name
            else reg.create("representation", n)
        )
        for n in names
    }
    rows = []
    encoded = {}
    for name, rep in reps.items():
        t0 = time.perf_counter()
        fields = rep.encode(g, ctx)
        t1 = time.perf_counter()
        back = rep.decode(fields, ctx)
        t2 = time.perf_counter()
        encoded[name] = fields
        ref = ctx.grasps_in(g, back.frame, "roundtrip")
        err = ErrorStats.between(ref, back)
        rows.append(
            {
                "representation": name,
                "fields": ", ".join(f.name for f in rep.fields),
                "frame": back.frame,
                "n": len(g),
                **{f"max_{k}": v for k, v in err.__dict__.items()},
                "encode_grasps_per_s": len(g) / max(t1 - t0, 1e-12),
                "decode_grasps_per_s": len(g) / max(t2 - t1, 1e-12),
            }
        )
    conversions = []
    for a in names:
        for b in names:
            if a == b:
                continue
            fields_b = convert(encoded[a], reps[a], reps[b], ctx)
            back = reps[b].decode(fields_b, ctx)
            err = ErrorStats.between(ctx.grasps_in(g, back.frame, "roundtrip"), back)
            conversions.append({"source": a, "target": b, **{f"max_{k}": v for k, v in err.__dict__.items()}})
    return {
        "config": cfg.model_dump(),
        "n_grasps": len(g),
        "backend": cfg.backend,
        "dtype": cfg.dtype,
        "roundtrip": rows,
        "conversions": conversions,
    }


def format_tables(result: dict[str, Any]) -> str:
    """Markdown tables of a :func:`run_roundtrip` result."""
    lines = [
        f"Round trip of {result['n_grasps']} grasps ({result['backend']}, {result['dtype']}): decode(encode(g)) vs g",
        "",
        "| representation | fields | frame | max dt (m) | max dR (deg) | max dw (m) "
        "| encode (grasps/s) | decode (grasps/s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in result["roundtrip"]:
        lines.append(
            f"| {r['representation']} | {r['fields']} | {r['frame']} | {r['max_translation_m']:.2e} | "
            f"{r['max_rotation_deg']:.2e} | {r['max_width_m']:.2e} | {r['encode_grasps_per_s']:.3g} | "
            f"{r['decode_grasps_per_s']:.3g} |"
        )
    if result["conversions"]:
        lines += [
            "",
            "Conversion A -> B through the canonical GraspSet: B.decode(convert(A.encode(g))) vs g",
            "",
            "| from | to | max dt (m) | max dR (deg) | max dw (m) |",
            "|---|---|---|---|---|",
        ]
        for c in result["conversions"]:
            lines.append(
                f"| {c['source']} | {c['target']} | {c['max_translation_m']:.2e} | {c['max_rotation_deg']:.2e} | "
                f"{c['max_width_m']:.2e} |"
            )
    return "\n".join(lines)

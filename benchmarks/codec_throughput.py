"""Encode/decode throughput of every registered codec: vectorised (numpy, torch CPU) vs the
per-grasp reference loop written straight from the equations.

    python benchmarks/codec_throughput.py                 # 1e6 grasps, reference on 2e4
    python benchmarks/codec_throughput.py --n 100000 --n-ref 5000 --threads 1

Prints grasps/s (best of ``--repeat`` runs) and the speed-up over the reference. The
reference is timed on a subset (it is ~1e4x slower) and its rate extrapolated.
"""

from __future__ import annotations

import argparse
import importlib
import time

import numpy as np
import torch

import graspkit
from graspkit.testing import random_tabletop_grasps, tabletop_context


def best_rate(fn, n: int, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n / best


def reference_module(rep):
    pkg = type(rep).__module__.rsplit(".", 1)[0]
    try:
        return importlib.import_module(f"{pkg}.reference")
    except ImportError:
        return None


def measure(rep, ctx, sets, args) -> list[list[str]]:
    """Rows ``[op, numpy rate, torch rate, reference rate, ratio]`` for one codec."""
    fields = {b: rep.encode(g, ctx) for b, g in sets.items()}
    ref = reference_module(rep)
    sub = sets["numpy"].subset(slice(0, args.n_ref))
    sub_fields = {k: v[: args.n_ref] for k, v in fields["numpy"].items()}
    ops = {
        "encode": (lambda b: lambda: rep.encode(sets[b], ctx), lambda: ref.encode_reference(sub, ctx)),
        "decode": (lambda b: lambda: rep.decode(fields[b], ctx), lambda: ref.decode_reference(sub_fields, ctx)),
    }
    rows = []
    for op, (fast, slow) in ops.items():
        rates = {b: best_rate(fast(b), args.n, args.repeat) for b in sets}
        if ref is not None:
            r_ref = best_rate(slow, args.n_ref, 1)
            ref_s, ratio = f"{r_ref:.3g}", f"{rates['numpy'] / r_ref:.0f}x"
        else:
            ref_s, ratio = "-", "-"
        rows.append([op, f"{rates['numpy']:.3g}", f"{rates['torch']:.3g}", ref_s, ratio])
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--n-ref", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0 = torch default)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    ctx = tabletop_context()
    grasps = random_tabletop_grasps(args.n, np.random.default_rng(0), ctx, frame="base")
    sets = {"numpy": grasps, "torch": grasps.torch()}
    print(
        f"{args.n} grasps, float64, torch threads {torch.get_num_threads()}, "
        f"numpy {np.__version__}, torch {torch.__version__}"
    )
    print()
    print("| codec | op | numpy (grasps/s) | torch CPU (grasps/s) | reference loop (grasps/s) | numpy / reference |")
    print("|---|---|---|---|---|---|")
    for name in graspkit.list_representations():
        for row in measure(graspkit.get_representation(name), ctx, sets, args):
            print(f"| {name} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()

"""Encode/decode throughput of every registered codec next to the same-process memcpy rate.

    python benchmarks/codec_throughput.py                       # 1e6 grasps, reference on 2e4
    python benchmarks/codec_throughput.py --n 100000 --n-ref 2000 --compile none
    python benchmarks/codec_throughput.py --block 2048          # another numpy block size

For each codec and operation it prints grasps/s (best of ``--repeat``) of:

* ``numpy`` (the blocked numpy kernels, ``fused.kernel_backend("numpy")``), ``numba`` (the
  numba loops, ``kernel_backend("numba")``; their first call's compile or cache-load time is
  printed below the table) and ``torch`` (CPU eager), each validated (the default) and trusted
  (``validate=False``), with fresh outputs and with caller buffers (``out=``, allocated and
  written once before the timing, as a caller decoding batch after batch would);
* ``torch compiled``: ``compile=True`` (``torch.compile``, inductor), trusted; the first call's
  compile time is printed below the table (``--compile none`` skips it, ``all`` also compiles
  encode and the autograd decode);
* ``torch autograd``: forward + backward of decode (``sum`` of poses and contacts), fields with
  ``requires_grad``;
* ``cuda`` rows (trusted, validated, autograd) when a CUDA device is present, naming the card;
* ``floor``: allocating and filling arrays of the decoded poses' and contacts' shapes, no
  arithmetic: what returning fresh outputs costs by itself;
* the per-grasp reference loop (timed on ``--n-ref`` grasps; its rate is extrapolated) and the
  speed-up of the best numpy or numba path over it.

``memcpy`` is a plain copy (``np.copyto`` into a preallocated buffer, or ``Tensor.copy_`` on the
GPU) of as many bytes as the operation's inputs (the fields for decode, the grasps' poses and
widths for encode), timed best-of-``--repeat`` immediately before each figure, in grasps/s; the
headline column ``% memcpy`` is the codec's rate as a fraction of it (wall-clock);
``% memcpy, CPU time`` is the same ratio of rates counted in this thread's CPU time
(``time.thread_time``), which discounts the time the process waits for a core on a shared
machine (the short memcpy is rarely descheduled, the codec's second often is). Decode writes about three
times the bytes it reads (a pose is 128 B), so 100 % is out of reach by construction: the figure
says how close the arithmetic runs to the memory system, measured under whatever load the
machine has at the time (the load average is printed).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import os
import time
from collections.abc import Callable

import numpy as np
import torch

import graspkit
from graspkit.core import fused, numba_kernels
from graspkit.testing import random_tabletop_grasps, tabletop_context


def best_time(fn: Callable[[], object], repeat: int, sync: Callable[[], None] | None = None) -> tuple[float, float]:
    """Best-of-``repeat`` (wall-clock seconds, CPU seconds of this thread) of ``fn()``."""
    wall = cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.thread_time()
        out = fn()
        if sync is not None:
            sync()
        wall, cpu = min(wall, time.perf_counter() - t0), min(cpu, time.thread_time() - c0)
        del out
    return wall, cpu


class Memcpy:
    """Best-of-``repeat`` copy rate of ``nbytes`` bytes, in grasps/s for ``n`` grasps."""

    def __init__(self, repeat: int, device: str = "cpu") -> None:
        self.repeat = repeat
        self.device = device
        self._buffers: dict[int, tuple] = {}

    def rate(self, nbytes: int, n: int) -> tuple[float, float]:
        """(wall-clock, CPU-time) rates in grasps/s."""
        if nbytes not in self._buffers:
            if self.device == "cpu":
                src = np.random.default_rng(0).random(nbytes // 8)
                self._buffers[nbytes] = (src, np.empty_like(src))
            else:
                src = torch.rand(nbytes // 8, dtype=torch.float64, device=self.device)
                self._buffers[nbytes] = (src, torch.empty_like(src))
        src, dst = self._buffers[nbytes]
        if self.device == "cpu":
            wall, cpu = best_time(lambda: np.copyto(dst, src), self.repeat)
        else:
            wall, cpu = best_time(lambda: dst.copy_(src), self.repeat, torch.cuda.synchronize)
        return n / wall, n / cpu


def nbytes_of(arrays) -> int:
    total = 0
    for a in arrays:
        total += a.element_size() * a.numel() if isinstance(a, torch.Tensor) else a.nbytes
    return total


def fill_outputs(shapes) -> list[np.ndarray]:
    """Fresh float64 arrays of the decoded set's shapes, each byte written once: the cost of
    the output alone (page faults included), a floor for any decode that returns new arrays."""
    out = [np.empty(s) for s in shapes]
    for a in out:
        a.fill(1.0)
    return out


def reference_module(rep):
    pkg = type(rep).__module__.rsplit(".", 1)[0]
    try:
        return importlib.import_module(f"{pkg}.reference")
    except ImportError:
        return None


def autograd_step(rep, fields, ctx, validate: bool) -> Callable[[], object]:
    leaves = {k: v.detach().clone().requires_grad_(True) for k, v in fields.items()}

    def step():
        g = rep.decode(leaves, ctx, validate=validate)
        (g.poses.sum() + g.contacts.sum()).backward()
        return g

    return step


def measure(name: str, ctx, grasps, args, memcpy: Memcpy, notes: list[str]) -> list[list[str]]:
    rep = graspkit.get_representation(name)
    n = len(grasps)
    sets = {"numpy": grasps, "torch": grasps.torch()}
    fields = {b: rep.encode(g, ctx) for b, g in sets.items()}
    in_bytes = {
        "encode": nbytes_of([grasps.poses, grasps.widths]),
        "decode": nbytes_of(fields["numpy"].values()),
    }
    rows: list[list[str]] = []
    back = rep.decode(fields["numpy"], ctx)

    def row(op: str, path: str, fn: Callable[[], object], sync=None, mc: Memcpy = memcpy) -> float:
        m, m_cpu = mc.rate(in_bytes[op], n)
        wall, cpu = best_time(fn, args.repeat, sync)
        r, r_cpu = n / wall, n / cpu
        cpu_frac = f"{100 * r_cpu / m_cpu:.1f} %" if mc.device == "cpu" else "-"
        rows.append([name, op, path, f"{r:.3g}", f"{m:.3g}", f"{100 * r / m:.1f} %", cpu_frac, ""])
        if path.startswith(("numpy", "numba")) and r > best_numpy.get(op, (0.0, 0))[0]:
            best_numpy[op] = (r, len(rows) - 1)
        return r

    best_numpy: dict[str, tuple[float, int]] = {}
    for op in ("encode", "decode"):

        def call(backend: str, validate: bool, rep=rep, op=op, out=None, kernels: str = "numpy"):
            """``kernels``: :func:`fused.kernel_backend` for numpy inputs (``"numba"`` rows)."""

            def run():
                with fused.kernel_backend(kernels):
                    if op == "encode":
                        return rep.encode(sets[backend], ctx, validate=validate, out=out)
                    return rep.decode(fields[backend], ctx, validate=validate, out=out)

            return run

        def buffers(backend: str, op=op):
            """Caller buffers for ``out=``, written once beforehand (no page faults in the timing)."""
            if op == "encode":
                out = {k: np.ones(v.shape) for k, v in fields["numpy"].items()}
            else:
                out = (np.ones((n, 4, 4)), np.ones((n, 2, 3)))
            if backend == "torch" and op == "encode":
                return {k: torch.from_numpy(v) for k, v in out.items()}
            return tuple(map(torch.from_numpy, out)) if backend == "torch" else out

        if "numpy" in args.paths:
            row(op, "numpy validated", call("numpy", True))
            row(op, "numpy trusted", call("numpy", False))
            row(op, "numpy validated, out=", call("numpy", True, out=buffers("numpy")))
            row(op, "numpy trusted, out=", call("numpy", False, out=buffers("numpy")))
        if "numba" in args.paths and numba_kernels.available():
            for validate in (True, False):  # the first call compiles or loads the disk cache
                t0 = time.perf_counter()
                with fused.kernel_backend("numba"):
                    sub = grasps.subset(slice(0, 4))
                    rep.encode(sub, ctx, validate=validate) if op == "encode" else rep.decode(
                        rep.encode(sub, ctx), ctx, validate=validate
                    )
                notes.append(f"{name} {op} numba validate={validate}: first call {time.perf_counter() - t0:.2f} s")
            row(op, "numba validated", call("numpy", True, kernels="numba"))
            row(op, "numba trusted", call("numpy", False, kernels="numba"))
            row(op, "numba validated, out=", call("numpy", True, out=buffers("numpy"), kernels="numba"))
            row(op, "numba trusted, out=", call("numpy", False, out=buffers("numpy"), kernels="numba"))
        if op == "decode":
            out_shapes = [(n, *a.shape[1:]) for a in (back.poses, back.contacts)]
            row(op, "floor: allocate + fill the outputs, no arithmetic", lambda s=out_shapes: fill_outputs(s))
        if "torch" not in args.paths:
            continue
        row(op, "torch validated", call("torch", True))
        row(op, "torch trusted", call("torch", False))
        row(op, "torch trusted, out=", call("torch", False, out=buffers("torch")))
        if args.compile == "all" or (args.compile == "decode" and op == "decode"):
            crep = type(rep)(compile=True)
            t0 = time.perf_counter()
            (
                crep.encode(sets["torch"], ctx, validate=False)
                if op == "encode"
                else crep.decode(fields["torch"], ctx, validate=False)
            )
            notes.append(f"{name} {op}: torch.compile first call {time.perf_counter() - t0:.1f} s")
            if op == "encode":
                row(op, "torch compiled trusted", lambda crep=crep: crep.encode(sets["torch"], ctx, validate=False))
            else:
                row(op, "torch compiled trusted", lambda crep=crep: crep.decode(fields["torch"], ctx, validate=False))
                row(op, "torch compiled validated", lambda crep=crep: crep.decode(fields["torch"], ctx))
                bufs = buffers("torch")
                row(
                    op,
                    "torch compiled trusted, out=",
                    lambda crep=crep, bufs=bufs: crep.decode(fields["torch"], ctx, validate=False, out=bufs),
                )
        if op == "decode":
            row(op, "torch autograd validated (fwd+bwd)", autograd_step(rep, fields["torch"], ctx, True))
            row(op, "torch autograd trusted (fwd+bwd)", autograd_step(rep, fields["torch"], ctx, False))
            if args.compile == "all":
                crep = type(rep)(compile=True)
                step = autograd_step(crep, fields["torch"], ctx, False)
                t0 = time.perf_counter()
                step()
                notes.append(f"{name} decode autograd: torch.compile first call {time.perf_counter() - t0:.1f} s")
                row(op, "torch compiled autograd trusted (fwd+bwd)", step)
        if torch.cuda.is_available():
            cuda = Memcpy(args.repeat, "cuda")
            sync = torch.cuda.synchronize
            card = torch.cuda.get_device_name()
            if op == "encode":
                gc = sets["torch"].torch(device="cuda")
                row(op, f"cuda trusted ({card})", lambda gc=gc: rep.encode(gc, ctx, validate=False), sync, cuda)
                row(op, f"cuda validated ({card})", lambda gc=gc: rep.encode(gc, ctx), sync, cuda)
            else:
                fc = {k: v.cuda() for k, v in fields["torch"].items()}
                row(op, f"cuda trusted ({card})", lambda fc=fc: rep.decode(fc, ctx, validate=False), sync, cuda)
                row(op, f"cuda validated ({card})", lambda fc=fc: rep.decode(fc, ctx), sync, cuda)
                row(op, f"cuda autograd trusted ({card})", autograd_step(rep, fc, ctx, False), sync, cuda)

    ref = reference_module(rep)
    if ref is not None and args.n_ref > 0:
        sub = grasps.subset(slice(0, args.n_ref))
        sub_fields = {k: v[: args.n_ref] for k, v in fields["numpy"].items()}
        for op, slow in (
            ("encode", lambda: ref.encode_reference(sub, ctx)),
            ("decode", lambda: ref.decode_reference(sub_fields, ctx)),
        ):
            r_ref = args.n_ref / best_time(slow, 1)[0]
            rows.append([name, op, f"reference loop ({args.n_ref} grasps)", f"{r_ref:.3g}", "", "", "", ""])
            if op in best_numpy:
                r_best, i_best = best_numpy[op]
                rows[i_best][7] = f"{r_best / r_ref:.0f}x"
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--n-ref", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0 = torch default)")
    ap.add_argument("--compile", choices=("none", "decode", "all"), default="decode")
    ap.add_argument("--block", type=int, default=0, help="rows per block on numpy (0 = graspkit's default)")
    ap.add_argument("--codecs", nargs="*", default=None, help="codec names (default: every registered one)")
    ap.add_argument(
        "--paths",
        nargs="*",
        choices=("numpy", "numba", "torch"),
        default=("numpy", "numba", "torch"),
        help="which rows (torch: eager, compiled, autograd, cuda and the floor; default all)",
    )
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.block:
        fused.BLOCK = args.block

    ctx = tabletop_context()
    grasps = random_tabletop_grasps(args.n, np.random.default_rng(0), ctx, frame="base")
    print(
        f"{args.n} grasps, float64, numpy block {fused.BLOCK}, torch block {fused.TORCH_BLOCK}, torch threads "
        f"{torch.get_num_threads()}, numpy {np.__version__}, torch {torch.__version__}, "
        f"numba {numba_kernels.numba.__version__ if numba_kernels.available() else 'absent'}, "
        f"load average {os.getloadavg()[0]:.1f} at start"
    )
    print()
    print(
        "| codec | op | path | grasps/s | memcpy of the inputs (grasps/s) | % memcpy | % memcpy, CPU time "
        "| best numpy/numba / reference |"
    )
    print("|---|---|---|---|---|---|---|---|")
    memcpy = Memcpy(args.repeat)
    notes: list[str] = []
    for name in args.codecs or graspkit.list_representations():
        if "validate" not in inspect.signature(graspkit.get_representation(name).decode).parameters:
            notes.append(f"{name}: no validate= keyword (no fused fast path), skipped")
            continue
        for r in measure(name, ctx, grasps, args, memcpy, notes):
            print("| " + " | ".join(r) + " |", flush=True)
    print()
    for line in notes:
        print(line)
    if not torch.cuda.is_available():
        print("no CUDA device: no cuda rows")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()

"""Run-time plumbing of training: devices, torch.distributed (torchrun), seeds and RNG state.

Seeding scheme (what makes an interrupted-and-resumed run equal an uninterrupted one):
    every random stream is a pure function of the run's ``seed`` and a position, never of the
    history. :func:`derive_seed` hashes ``(seed, *position)`` with numpy's ``SeedSequence``;
    the trainer draws each epoch's image order from ``derive_seed(seed, stage, epoch)`` and
    re-seeds torch's global RNG (dropout, drop-path) with ``derive_seed(seed, stage, epoch, batch)``
    before every image batch. The process RNG states are still saved in checkpoints and restored
    (:func:`capture_rng_state` / :func:`restore_rng_state`).
"""

from __future__ import annotations

import os
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from graspkit.core.errors import ConfigError
from graspkit.pipeline.device import resolve_device


def derive_seed(seed: int, *position: int) -> int:
    """A 63-bit seed for ``position`` (e.g. ``(stage, epoch, batch)``) of a run seeded with ``seed``.

    The position's length is hashed too: ``SeedSequence`` pads its entropy with zeros, so
    ``(0, 0)`` and ``(0, 0, 0)`` would otherwise collide."""
    entropy = [int(seed) % 2**63, len(position), *(int(p) for p in position)]
    state = np.random.SeedSequence(entropy).generate_state(2, np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & (2**63 - 1)


def seed_everything(seed: int) -> None:
    """Seed python ``random``, numpy's global RNG and torch (CPU and every CUDA device)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def seed_worker(worker_id: int) -> None:
    """DataLoader ``worker_init_fn``: seed numpy and ``random`` from the worker's torch seed (which
    the loader derives from its generator), so workers are reproducible too."""
    s = torch.initial_seed() % 2**32
    np.random.seed(s)
    random.seed(s)


def capture_rng_state() -> dict[str, Any]:
    """Python, numpy, torch (and CUDA) RNG states, in a form ``torch.load(weights_only=True)`` reads."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy": {"kind": kind, "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)), "pos": int(pos),
                  "has_gauss": int(has_gauss), "gauss": float(gauss)},
        "torch": torch.get_rng_state(),
    }  # fmt: skip
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: Mapping[str, Any]) -> None:
    """Inverse of :func:`capture_rng_state` (CUDA states only when CUDA is available)."""
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


@dataclass(frozen=True)
class DistInfo:
    """The process's place in a (possibly single-process) run.

    Attributes:
        rank, world_size, local_rank: torchrun's ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` (0, 1, 0 alone).
        device: where this rank computes.
        enabled: torch.distributed was initialised (``WORLD_SIZE > 1``).
    """

    rank: int
    world_size: int
    local_rank: int
    device: torch.device
    enabled: bool

    @property
    def is_main(self) -> bool:
        """Rank 0: the only process that writes files, logs and progress bars."""
        return self.rank == 0


def init_distributed(device_spec: str) -> DistInfo:
    """Initialise torch.distributed when launched by torchrun with ``WORLD_SIZE > 1``.

    Backend: NCCL on CUDA, Gloo on the CPU; rendezvous from torchrun's environment (``env://``).
    A single process (no torchrun, or ``WORLD_SIZE=1``) gets ``enabled=False`` and no process group.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    device = resolve_device(device_spec, local_rank=local)
    if world <= 1:
        return DistInfo(0, 1, 0, device, False)
    import torch.distributed as dist

    if device.type == "cuda":
        torch.cuda.set_device(device)
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return DistInfo(dist.get_rank(), dist.get_world_size(), local, device, True)


def shutdown_distributed(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist

        if dist.is_initialized():
            dist.destroy_process_group()


def broadcast_object(info: DistInfo, obj: Any) -> Any:
    """Rank 0's ``obj`` on every rank (identity when not distributed)."""
    if not info.enabled:
        return obj
    import torch.distributed as dist

    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def barrier(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist

        dist.barrier()


def all_reduce_sum(info: DistInfo, values: Sequence[float]) -> list[float]:
    """Element-wise sum over ranks (float64; identity when not distributed)."""
    if not info.enabled:
        return [float(v) for v in values]
    import torch.distributed as dist

    t = torch.tensor([float(v) for v in values], dtype=torch.float64, device=_comm_device(info))
    dist.all_reduce(t, op=dist.ReduceOp.SUM)
    return t.cpu().tolist()


def all_reduce_max_int(info: DistInfo, value: int) -> int:
    """Maximum of an integer over ranks (identity when not distributed)."""
    if not info.enabled:
        return int(value)
    import torch.distributed as dist

    t = torch.tensor([int(value)], dtype=torch.int64, device=_comm_device(info))
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return int(t.item())


def _comm_device(info: DistInfo) -> torch.device:
    return info.device if info.device.type == "cuda" else torch.device("cpu")


def epoch_batches(
    n_items: int, batch_size: int, *, seed: int, position: Sequence[int], rank: int = 0, world_size: int = 1
) -> list[list[int]]:
    """This rank's batches of item indices for one epoch.

    The order is ``randperm(n_items)`` drawn from ``derive_seed(seed, *position)``; with several
    ranks it is padded by wrapping around to a multiple of ``world_size`` (as
    ``DistributedSampler``) and rank ``r`` takes every ``world_size``-th item from ``r``, so every
    rank has the same number of batches. The last batch may be smaller (nothing is dropped).
    """
    if n_items < 1:
        raise ConfigError("epoch_batches: no items")
    g = torch.Generator().manual_seed(derive_seed(seed, *position))
    order = torch.randperm(n_items, generator=g).tolist()
    if world_size > 1:
        total = -(-n_items // world_size) * world_size
        order = (order * (total // n_items + 1))[:total]
        order = order[rank::world_size]
    return [order[i : i + batch_size] for i in range(0, len(order), batch_size)]

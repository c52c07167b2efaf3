"""Per-stage wall-clock timing of :meth:`GraspPipeline.predict`.

Stages (milliseconds, for the whole batch):
    * ``detector``: ``pipeline.detector.detect`` (heatmap network + NMS/top-k, or the oracle);
    * ``normal_source``: ``pipeline.normal_maps`` (the normal network, depth normals, ...);
    * ``crops_head``: ``pipeline.keypoint_fields`` (RoI crops of RGB || normals + the head) and
      ``pipeline.dense_maps`` (a dense head's one pass over the image, which ``predict`` runs
      before reading the maps at the keypoints); a call nested in another of the same stage
      counts once;
    * ``decode``: the rest of ``predict`` (representation decode, feasibility masks, moving the
      fields to the host): ``total - detector - normal_source - crops_head``;
    * ``total``: the whole ``predict`` call.

:class:`GraspPipeline` has no timing hooks, so :func:`timed_predict` wraps those three bound
methods with instance attributes for the duration of one call and removes them afterwards (the
class methods are untouched; nothing else changes). On CUDA each boundary synchronises the device
so that a stage's time is its own (asynchronous kernels would otherwise be charged to a later stage).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from typing import Any

import torch

__all__ = ["STAGES", "timed_predict"]

STAGES: tuple[str, ...] = ("detector", "normal_source", "crops_head", "decode", "total")
_MISSING = object()


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed_predict(pipeline: Any, batch: Mapping[str, Any]) -> tuple[Any, dict[str, float]]:
    """``pipeline.predict(batch)`` and its stage times in milliseconds (module docstring).

    Args:
        pipeline: a :class:`~graspkit.pipeline.pipeline.GraspPipeline`.
        batch: its input batch (``batch["image"]`` decides the device that is synchronised).

    Returns:
        ``(prediction, {stage: ms})`` with the keys :data:`STAGES`.
    """
    device = batch["image"].device
    spent = {"detector": 0.0, "normal_source": 0.0, "crops_head": 0.0}
    active: set[str] = set()

    def wrap(stage: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            if stage in active:  # nested in a timed call of the same stage: counted there
                return fn(*args, **kwargs)
            active.add(stage)
            _sync(device)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                _sync(device)
                spent[stage] += time.perf_counter() - t0
                active.discard(stage)

        return timed

    targets = [
        (pipeline.detector, "detect", "detector"),
        (pipeline, "normal_maps", "normal_source"),
        (pipeline, "keypoint_fields", "crops_head"),
        (pipeline, "dense_maps", "crops_head"),
    ]
    installed: list[tuple[Any, str, Any]] = []
    try:
        for owner, attr, stage in targets:
            previous = owner.__dict__.get(attr, _MISSING)  # an instance attribute to restore, if any
            setattr(owner, attr, wrap(stage, getattr(owner, attr)))
            installed.append((owner, attr, previous))
        _sync(device)
        t0 = time.perf_counter()
        prediction = pipeline.predict(batch)
        _sync(device)
        total = time.perf_counter() - t0
    finally:
        for owner, attr, previous in reversed(installed):
            delattr(owner, attr)
            if previous is not _MISSING:
                setattr(owner, attr, previous)
    ms = {k: 1e3 * v for k, v in spent.items()}
    ms["total"] = 1e3 * total
    ms["decode"] = max(0.0, ms["total"] - ms["detector"] - ms["normal_source"] - ms["crops_head"])
    return prediction, {k: ms[k] for k in STAGES}

"""Stage-wise training of a :class:`~graspkit.pipeline.GraspPipeline`, checkpointed and resumable, then
evaluation on the held-out root (:func:`run_training`).

Order of events (see :mod:`graspkit.train.stages` for the stages themselves):

1. torch.distributed is initialised under torchrun (``WORLD_SIZE > 1``; rank 0's output directory
   is used by every rank); seeds are set; the pipeline is built from the config (weights
   initialised from ``seed``) and the crops are checked against the head with one dry forward.
2. With ``resume=true`` the newest checkpoint of ``<output_dir>/checkpoints`` is loaded: every
   weight, the position (stage, epoch, batch, global step), the current stage's optimizer and
   scheduler state, the RNG states. Its config must agree with the current one except for the
   run-only keys (:data:`graspkit.train.config.RUN_ONLY_KEYS`).
3. For each stage: the other components are frozen (eval mode, not optimised), the stage's
   component is wrapped in ``DistributedDataParallel`` when distributed, and trained for its
   epochs with Adam/AdamW. Each epoch's image order comes from the run seed and the position
   only; torch's global RNG is re-seeded per image batch likewise (:mod:`graspkit.train.runtime`),
   so resuming at any checkpoint reproduces the uninterrupted run exactly on deterministic ops.
   A checkpoint is written after every epoch, every ``checkpoint_every_n_steps`` steps, at the end
   of each stage, and when ``max_steps`` stops the run.
4. Rank 0 writes the final model (``<output_dir>/model``), evaluates it on ``data.test`` and writes
   ``metrics.json`` / ``metrics.md``; TensorBoard scalars (x axis: the global optimizer step) go to
   ``<output_dir>/tensorboard``: ``train/<stage>/<loss, loss_<field>, lr>`` per step,
   ``epoch/<stage>/<train_loss, val_loss>`` per epoch, ``eval/<class>/<metric>`` at the end.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypedDict

import torch
from torch import nn

from graspkit.components.layers import eval_mode
from graspkit.core.errors import ConfigError
from graspkit.data.dataset import move_to_device
from graspkit.io import atomic_write_json, atomic_write_text
from graspkit.progress import progress
from graspkit.train import runtime as rt
from graspkit.train.augment import augment_batch
from graspkit.train.checkpoint import (
    CONFIG_FILE,
    MODEL_DIR,
    Checkpointer,
    checkpoint_name,
    config_document,
    load_state_dict_strict,
    load_weights,
    read_config,
    save_model,
)
from graspkit.train.config import STAGE_ORDER, StageConfig, TrainConfig
from graspkit.train.stages import Stage, make_stage

METRICS_FILE = "metrics.json"
METRICS_TABLE_FILE = "metrics.md"
TENSORBOARD_DIR = "tensorboard"


@dataclass
class Position:
    """Where a run stands: the next image batch to run is ``batch`` of ``epoch`` of ``stages[stage]``."""

    stage: int = 0
    epoch: int = 0
    batch: int = 0
    global_step: int = 0

    def as_dict(self) -> dict[str, int]:
        return {"stage": self.stage, "epoch": self.epoch, "batch": self.batch, "global_step": self.global_step}


class StageRecord(TypedDict, total=False):
    """What one stage did: an entry of :attr:`TrainResult.stages`, of the checkpoints' ``history``
    and of ``metrics.json``'s ``training.stages`` (a plain dict on disk; keys appear as they become
    known).

    Attributes:
        status: ``"running"``, ``"trained"`` or ``"skipped"``.
        reason: why a skipped stage was skipped (only key besides ``status`` then).
        unit: what ``items`` counts (``"images"``, ``"crops"``).
        steps: optimizer steps. items: items trained on. skipped_items: items that could not
            contribute (counted, never silently dropped).
        seconds: wall time spent in the stage's training batches (held-out validation excluded).
        epochs: epochs finished. train_loss: mean loss of the last finished epoch (None: no item).
        val_loss: held-out loss of the last validated epoch.
        items_per_s: ``items / seconds`` once trained.
    """

    status: Literal["running", "trained", "skipped"]
    reason: str
    unit: str
    steps: int
    items: int
    seconds: float
    skipped_items: int
    epochs: int
    train_loss: float | None
    val_loss: float | None
    items_per_s: float | None


def new_stage_record(unit: str) -> StageRecord:
    """The record of a stage that starts training."""
    return StageRecord(status="running", unit=unit, steps=0, items=0, seconds=0.0, skipped_items=0)


@dataclass
class TrainResult:
    """What :func:`run_training` returns.

    Attributes:
        output_dir: where everything was written.
        completed: every stage finished (False when ``max_steps`` stopped the run).
        position: where the run stopped.
        stages: per stage, its :class:`StageRecord`.
        metrics: the :func:`evaluate_pipeline` result (None when not evaluated).
        objective: ``metrics["metrics"]["overall"][eval.objective]``; ``inf`` when there is none
            (not evaluated, interrupted, or the metric is undefined).
    """

    output_dir: Path
    completed: bool
    position: Position
    stages: dict[str, StageRecord] = field(default_factory=dict)
    metrics: dict[str, Any] | None = None
    objective: float = math.inf


# ----------------------------------------------------------------------------------- helpers
def _make_optimizer(cfg: Any, params: Any) -> torch.optim.Optimizer:
    cls = torch.optim.Adam if cfg.optimizer == "adam" else torch.optim.AdamW
    return cls(params, lr=cfg.lr, betas=tuple(cfg.betas), weight_decay=cfg.weight_decay)


def _make_scheduler(cfg: Any, optimizer: torch.optim.Optimizer, steps_per_epoch: int) -> Any:
    if cfg.scheduler == "multistep":
        return torch.optim.lr_scheduler.MultiStepLR(optimizer, milestones=list(cfg.milestones), gamma=cfg.gamma)
    if cfg.scheduler == "onecycle":
        return torch.optim.lr_scheduler.OneCycleLR(
            optimizer, max_lr=cfg.lr, epochs=max(1, cfg.epochs), steps_per_epoch=max(1, steps_per_epoch),
            div_factor=cfg.div_factor, final_div_factor=cfg.final_div_factor,
        )  # fmt: skip
    return None


def _datasets(conf: TrainConfig, representation: Any) -> tuple[Any, Any]:
    from graspkit.data.dataset import GraspSceneDataset

    kw = {
        "representation": representation,
        "heatmap_stride": conf.data.heatmap_stride,
        "heatmap_radius": conf.data.heatmap_radius,
        "depth_source": conf.data.depth_source,
        "verify": conf.data.verify,
        "labels": conf.data.labels,
    }
    train = GraspSceneDataset(conf.data.train, **kw, approach_side=conf.data.approach_side,
                              depth_margin=conf.data.depth_margin, margin_member=conf.data.margin_member)  # fmt: skip
    test = GraspSceneDataset(conf.data.test, **kw) if conf.data.test else None
    return train, test


def _check_crops(pipeline: nn.Module, in_chans: int) -> None:
    """One dry forward of the head on a crop of the configured size (e.g. Swin-B needs 112 px);
    nothing to check for a dense head (it reads whole images)."""
    if getattr(pipeline.head, "input_kind", "crops") == "image":
        return
    size = pipeline.crop.size
    with eval_mode(pipeline.head):
        try:
            param = next(iter(pipeline.head.parameters()))
            with torch.no_grad():
                pipeline.head(torch.zeros((1, in_chans, size, size), device=param.device, dtype=param.dtype))
        except Exception as exc:
            raise ConfigError(
                f"crop.size={size}: the head's backbone cannot take {in_chans}x{size}x{size} crops ({exc}); "
                "e.g. backbone=swin_base_paper needs crop.size=112"
            ) from exc


def _loader(dataset: Any, batches: list[list[int]], conf: TrainConfig, seed: int) -> Any:
    from torch.utils.data import DataLoader

    from graspkit.data.dataset import collate_grasp_scenes

    return DataLoader(
        dataset, batch_sampler=batches, collate_fn=collate_grasp_scenes, num_workers=conf.data.num_workers,
        worker_init_fn=rt.seed_worker, generator=torch.Generator().manual_seed(seed),
    )  # fmt: skip


class _Writer:
    """TensorBoard on rank 0; no-op elsewhere."""

    def __init__(self, directory: Path | None, purge_step: int) -> None:
        self.w = None
        if directory is not None:
            from torch.utils.tensorboard import SummaryWriter

            self.w = SummaryWriter(log_dir=str(directory), purge_step=purge_step if purge_step > 1 else None)

    def scalar(self, tag: str, value: float, step: int) -> None:
        if self.w is not None and value is not None and math.isfinite(float(value)):
            self.w.add_scalar(tag, float(value), step)

    def close(self) -> None:
        if self.w is not None:
            self.w.close()


# ----------------------------------------------------------------------------------- the trainer
@dataclass
class _StageRun:
    """The working state of one stage's training (:meth:`Trainer._start_stage` builds it)."""

    stage: Stage
    cfg: StageConfig
    module: nn.Module  # the component trained
    forward: nn.Module  # what the step calls: ``module``, or its DistributedDataParallel wrapper
    stage_index: int  # in STAGE_ORDER (seeds depend on the stage's identity, not its slot)
    optimizer: torch.optim.Optimizer
    scheduler: Any
    record: StageRecord  # the stage's entry of Trainer.history, updated in place
    running: tuple[float, int] = (0.0, 0)  # (sum of loss * items, items) of the epoch so far
    clock: float = 0.0  # perf_counter() since which time is not yet in record["seconds"]
    epoch_start: tuple[int, int] = (0, 0)  # (items, steps) of the record when the epoch began


def _step_with_warmup(optimizer: Any, step: int, warmup_steps: int) -> None:
    """``optimizer.step()``, with every group's learning rate scaled by ``(step + 1) / warmup_steps``
    while ``step < warmup_steps`` (restored afterwards, so schedulers see their own rates)."""
    if step >= warmup_steps:
        optimizer.step()
        return
    factor = (step + 1) / warmup_steps
    saved = [g["lr"] for g in optimizer.param_groups]
    for g in optimizer.param_groups:
        g["lr"] = g["lr"] * factor
    try:
        optimizer.step()
    finally:
        for g, lr in zip(optimizer.param_groups, saved, strict=True):
            g["lr"] = lr


class Trainer:
    """The state of one training run (use :func:`run_training`)."""

    def __init__(self, conf: TrainConfig, output_dir: Path, dist: rt.DistInfo, overrides: list[str]) -> None:
        from graspkit.pipeline import GraspPipeline

        self.conf = conf
        self.out = output_dir
        self.dist = dist
        self.overrides = overrides
        self.device = dist.device
        self.pipeline_config = conf.pipeline_config()
        torch.manual_seed(conf.seed)  # deterministic initial weights
        self.pipeline = GraspPipeline.from_config(self.pipeline_config).to(self.device)
        if conf.train.init:
            from graspkit.pipeline.checkpoint import load_component_weights

            saved = self.pipeline_config.model_dump(mode="json")
            for slot, path in conf.train.init.items():
                if path is None:
                    continue
                where = load_component_weights(self.pipeline, slot, path, expected=saved[slot])
                if dist.is_main:
                    print(f"init: {slot} weights from {where}")
        self.in_chans = 3 + int(getattr(self.pipeline.normal_source, "out_channels", 0))
        _check_crops(self.pipeline, self.in_chans)
        self.train_set, self.test_set = _datasets(conf, self.pipeline.representation)
        self.config_doc = config_document(
            self.pipeline_config.model_dump(mode="json"), conf.model_dump(mode="json")
        )  # fmt: skip
        self.ckpt = Checkpointer(output_dir / "checkpoints", keep=conf.train.keep_checkpoints)
        self.position = Position()
        self.history: dict[str, StageRecord] = {}
        self.resume_state: dict[str, Any] | None = None

    # ------------------------------------------------------------------ resume
    def restore(self) -> None:
        latest = self.ckpt.latest()
        if latest is None:
            if self.conf.resume and self.dist.is_main:
                print(f"resume=true: no checkpoint in {self.ckpt.root}; starting afresh")
            return
        if not self.conf.resume:
            raise ConfigError(
                f"{self.out} already holds checkpoints ({latest.name}); pass resume=true to continue that run "
                "or choose another output directory"
            )
        saved = read_config(latest)
        want = self.conf.resume_key()
        have = TrainConfig.model_validate(saved["train"]).resume_key()
        if want != have:
            diff = sorted(_diff_keys(have, want))
            raise ConfigError(f"resume=true: the config differs from the interrupted run's ({latest}) at {diff}")
        load_state_dict_strict(self.pipeline, load_weights(latest / "weights.safetensors", self.device), str(latest))
        state = self.ckpt.load_state(latest)
        self.position = Position(**state["position"])
        self.history = dict(state.get("history", {}))
        self.resume_state = state
        rt.restore_rng_state(state["rng"])
        if self.dist.is_main:
            print(f"resumed from {latest} at {self.position.as_dict()}")

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, stage: Stage | None, optimizer: Any, scheduler: Any, running: tuple[float, int]) -> None:
        if not self.dist.is_main:
            return
        state = {
            "position": self.position.as_dict(),
            "stage_name": stage.name if stage is not None else None,
            "optimizer": optimizer.state_dict() if optimizer is not None else None,
            "scheduler": scheduler.state_dict() if scheduler is not None else None,
            "running": {"loss_sum": float(running[0]), "items": int(running[1])},
            "rng": rt.capture_rng_state(),
            "history": self.history,
        }
        self.ckpt.save(checkpoint_name(self.position.global_step), self.pipeline, self.config_doc, state)

    # ------------------------------------------------------------------ stages
    def run(self, writer: _Writer) -> bool:
        """Train every remaining stage; False when ``max_steps`` stopped the run."""
        stages = self.conf.train.stages
        while self.position.stage < len(stages):
            stage = make_stage(stages[self.position.stage], self.pipeline, self.conf)
            reason = stage.skip_reason()
            cfg = self.conf.train.stage(stage.name)
            if reason is not None or cfg.epochs == 0:
                self.history[stage.name] = StageRecord(status="skipped", reason=reason or "epochs=0")
                if self.dist.is_main:
                    print(f"stage {stage.name}: skipped ({self.history[stage.name]['reason']})")
                self.position = Position(self.position.stage + 1, 0, 0, self.position.global_step)
                continue
            if not self._run_stage(stage, writer):
                return False
            self.position = Position(self.position.stage + 1, 0, 0, self.position.global_step)
            self.save_checkpoint(None, None, None, (0.0, 0))
        return True

    def _run_stage(self, stage: Stage, writer: _Writer) -> bool:
        """Train ``stage`` from the current position to its last epoch; False when ``max_steps``
        stopped the run (a checkpoint holds where)."""
        run = self._start_stage(stage)
        for epoch in range(self.position.epoch, run.cfg.epochs):
            if not self._train_epoch(run, epoch, writer):
                return False
            self._end_epoch(run, epoch, writer)
        self._finish_stage(run)
        return True

    # ------------------------------------------------------------------ the steps of a stage
    def _start_stage(self, stage: Stage) -> _StageRun:
        """Only ``stage``'s component trains (the rest frozen, in eval mode), wrapped in DDP when
        distributed; its optimizer, scheduler and record, restored when resuming inside this stage."""
        cfg = self.conf.train.stage(stage.name)
        module = stage.module
        for p in self.pipeline.parameters():
            p.requires_grad_(False)
        for p in module.parameters():
            p.requires_grad_(True)
        self.pipeline.eval()
        module.train()
        forward = self._distributed(module)
        stage_index = STAGE_ORDER.index(stage.name)  # seeds depend on the stage's identity, not its slot
        n_batches = len(self._batches(stage, stage_index, 0))
        optimizer = _make_optimizer(cfg, [p for p in module.parameters() if p.requires_grad])
        record = self.history.setdefault(stage.name, new_stage_record(stage.unit))
        run = _StageRun(
            stage=stage, cfg=cfg, module=module, forward=forward, stage_index=stage_index,
            optimizer=optimizer, scheduler=_make_scheduler(cfg, optimizer, n_batches), record=record,
        )  # fmt: skip
        self._resume_stage(run)
        stage.skipped_items = int(record.get("skipped_items", 0))
        return run

    def _distributed(self, module: nn.Module) -> nn.Module:
        """What the training step calls: ``module``, in ``DistributedDataParallel`` when distributed."""
        if not self.dist.enabled:
            return module
        from torch.nn.parallel import DistributedDataParallel

        return DistributedDataParallel(
            module, device_ids=[self.device.index] if self.device.type == "cuda" else None,
            find_unused_parameters=self.conf.train.find_unused_parameters,
        )  # fmt: skip

    def _resume_stage(self, run: _StageRun) -> None:
        """Load the optimizer, scheduler and running loss of a checkpoint taken inside this stage
        (the resume state is used once: later stages start afresh)."""
        state, self.resume_state = self.resume_state, None
        if state is None or state["position"]["stage"] != self.position.stage:
            return
        if state.get("optimizer") is not None:
            run.optimizer.load_state_dict(state["optimizer"])
        if run.scheduler is not None and state.get("scheduler") is not None:
            run.scheduler.load_state_dict(state["scheduler"])
        r = state.get("running", {})
        run.running = (float(r.get("loss_sum", 0.0)), int(r.get("items", 0)))

    def _train_epoch(self, run: _StageRun, epoch: int, writer: _Writer) -> bool:
        """The image batches of ``epoch`` from the current position, checkpointing when due;
        False when ``max_steps`` stopped the run."""
        conf, stage = self.conf, run.stage
        batches = self._batches(stage, run.stage_index, epoch)
        start = self.position.batch
        loader = _loader(self.train_set, batches[start:], conf, rt.derive_seed(conf.seed, run.stage_index, epoch, 2))
        bar = progress(
            enabled=conf.progress and self.dist.is_main,
            total=len(batches),
            initial=start,
            desc=f"{stage.name} {epoch + 1}/{run.cfg.epochs}",
            unit="batch",
            leave=False,
        )
        run.clock = time.perf_counter()
        run.epoch_start = (run.record["items"], run.record["steps"])
        for bi, raw in enumerate(loader, start=start):
            self._train_batch(run, epoch, bi, raw, writer, bar)
            self.position.batch = bi + 1
            if bar is not None:
                bar.update(1)
            run.record["skipped_items"] = stage.skipped_items
            stop = conf.train.max_steps is not None and self.position.global_step >= conf.train.max_steps
            if stop or self._checkpoint_due():
                self._add_time(run)
                self.save_checkpoint(stage, run.optimizer, run.scheduler, run.running)
            if stop:
                if bar is not None:
                    bar.close()
                if self.dist.is_main:
                    print(f"stopped at max_steps={conf.train.max_steps} (stage {stage.name}, epoch {epoch + 1}, "
                          f"batch {bi + 1}); continue with resume=true")  # fmt: skip
                return False
        if bar is not None:
            bar.close()
        return True

    def _checkpoint_due(self) -> bool:
        """The global step just crossed a multiple of ``checkpoint_every_n_steps``."""
        every, step = self.conf.train.checkpoint_every_n_steps, self.position.global_step
        return bool(every) and step // every > (step - 1) // every

    def _train_batch(self, run: _StageRun, epoch: int, bi: int, raw: Any, writer: _Writer, bar: Any) -> None:
        """Every optimizer step of image batch ``bi`` (one for most stages, one per crop chunk for
        dwa), seeded by the run seed and the position only."""
        seed, dist = self.conf.seed, self.dist
        torch.manual_seed(rt.derive_seed(seed, run.stage_index, epoch, bi))
        batch = move_to_device(raw, self.device)
        aug = torch.Generator().manual_seed(rt.derive_seed(seed, run.stage_index, epoch, bi, 4))
        batch = augment_batch(batch, self.conf.train.augment, aug)
        gen = torch.Generator().manual_seed(rt.derive_seed(seed, run.stage_index, epoch, bi, 1))
        # a stage whose step count depends on the batch (dwa) takes the maximum over ranks, so
        # every rank joins every gradient all-reduce
        n_steps = (
            rt.all_reduce_max_int(dist, run.stage.n_steps(batch)) if dist.enabled and run.stage.variable_steps else None
        )
        for loss, logs, n in run.stage.losses(batch, run.forward, gen, n_steps=n_steps):
            self._optimizer_step(run, loss)
            self._record_step(run, logs, n, writer, bar)

    def _optimizer_step(self, run: _StageRun, loss: torch.Tensor) -> None:
        """Backward, clip, step (with warm-up, and the per-step scheduler), count the step."""
        cfg = run.cfg
        run.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip_norm is not None:
            torch.nn.utils.clip_grad_norm_(run.module.parameters(), cfg.grad_clip_norm)
        _step_with_warmup(run.optimizer, run.record["steps"], cfg.warmup_steps)
        if cfg.scheduler == "onecycle":
            run.scheduler.step()
        self.position.global_step += 1
        run.record["steps"] += 1

    def _record_step(self, run: _StageRun, logs: dict[str, Any], n: int, writer: _Writer, bar: Any) -> None:
        """Count a step's ``n`` items into the record and the running loss; log and show it."""
        run.record["items"] += n
        if not n:
            return
        run.running = (run.running[0] + float(logs["loss"]) * n, run.running[1] + n)
        step = self.position.global_step
        if step % self.conf.train.log_every_n_steps == 0:
            for k, v in logs.items():
                writer.scalar(f"train/{run.stage.name}/{k}", float(v), step)
            writer.scalar(f"train/{run.stage.name}/lr", run.optimizer.param_groups[0]["lr"], step)
        if bar is not None:
            bar.set_postfix(loss=f"{float(logs['loss']):.4g}", refresh=False)

    def _add_time(self, run: _StageRun) -> None:
        now = time.perf_counter()
        run.record["seconds"] += now - run.clock
        run.clock = now

    def _end_epoch(self, run: _StageRun, epoch: int, writer: _Writer) -> None:
        """The epoch's train loss (over ranks), the per-epoch scheduler, the held-out loss when due,
        the epoch line, and a checkpoint at the start of the next epoch."""
        dist, stage, rec = self.dist, run.stage, run.record
        self._add_time(run)
        loss_sum, items = rt.all_reduce_sum(dist, run.running)
        train_loss = loss_sum / items if items else None
        rec.update(epochs=epoch + 1, train_loss=train_loss)
        if run.scheduler is not None and run.cfg.scheduler == "multistep":
            run.scheduler.step()
        writer.scalar(f"epoch/{stage.name}/train_loss", train_loss, self.position.global_step)
        val_every = self.conf.train.val_every_n_epochs
        if self.test_set is not None and val_every and (epoch + 1) % val_every == 0:
            if dist.is_main:
                rec["val_loss"] = self.validate(stage, run.stage_index, epoch)
                writer.scalar(f"epoch/{stage.name}/val_loss", rec["val_loss"], self.position.global_step)
            rt.barrier(dist)
        if dist.is_main:
            items0, steps0 = run.epoch_start
            done, steps = rec["items"] - items0, rec["steps"] - steps0
            print(
                f"stage {stage.name} epoch {epoch + 1}/{run.cfg.epochs}: train loss {_f(train_loss)}, "
                f"val loss {_f(rec.get('val_loss'))}, {steps} steps, {done} {stage.unit}"
            )
        run.running = (0.0, 0)
        self.position.epoch, self.position.batch = epoch + 1, 0
        self.save_checkpoint(stage, run.optimizer, run.scheduler, run.running)

    def _finish_stage(self, run: _StageRun) -> None:
        """Mark the stage trained (with its throughput) and unfreeze the pipeline."""
        rec = run.record
        rec["status"] = "trained"
        rec["items_per_s"] = rec["items"] / rec["seconds"] if rec["seconds"] > 0 else None
        for p in self.pipeline.parameters():
            p.requires_grad_(True)
        self.pipeline.eval()

    def _batches(self, stage: Stage, stage_index: int, epoch: int) -> list[list[int]]:
        return rt.epoch_batches(
            len(self.train_set), stage.images_per_batch, seed=self.conf.seed, position=(stage_index, epoch),
            rank=self.dist.rank, world_size=self.dist.world_size,
        )  # fmt: skip

    @torch.no_grad()
    def validate(self, stage: Stage, stage_index: int, epoch: int) -> float | None:
        """Mean stage loss on the held-out root (eval mode, rank 0, no DDP)."""
        module = stage.module
        module.eval()
        total, items = 0.0, 0
        skipped = stage.skipped_items
        try:
            batches = [list(range(i, min(i + stage.images_per_batch, len(self.test_set))))
                       for i in range(0, len(self.test_set), stage.images_per_batch)]  # fmt: skip
            for bi, raw in enumerate(_loader(self.test_set, batches, self.conf, 0)):
                batch = move_to_device(raw, self.device)
                gen = torch.Generator().manual_seed(rt.derive_seed(self.conf.seed, stage_index, epoch, bi, 3))
                for loss, _, n in stage.losses(batch, module, gen):
                    total += float(loss) * n
                    items += n
        finally:
            stage.skipped_items = skipped  # held-out skips are not training skips
            module.train()
        return total / items if items else None


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"


def _diff_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b)):
            out += _diff_keys(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


# ----------------------------------------------------------------------------------- entry point
def run_training(conf: TrainConfig, output_dir: str | Path, *, overrides: list[str] | None = None) -> TrainResult:
    """Train ``conf``'s pipeline stage by stage, checkpointing into ``output_dir``, then evaluate.

    Runs unchanged in one process or under ``torchrun`` (module docstring). Rank 0 writes
    ``config.json``, checkpoints, ``model/``, ``metrics.json``, ``metrics.md`` and TensorBoard
    events; every rank returns the same :class:`TrainResult` fields it knows (metrics on rank 0).

    Args:
        conf: the validated job configuration.
        output_dir: the run's directory (created).
        overrides: the Hydra overrides of the job, recorded in ``metrics.json``.
    """
    dist = rt.init_distributed(conf.device)
    try:
        out = Path(rt.broadcast_object(dist, str(Path(output_dir).resolve())))
        if conf.threads is not None:
            torch.set_num_threads(conf.threads)
        if conf.deterministic:
            os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # cuBLAS needs it for determinism
            torch.use_deterministic_algorithms(True)
            torch.backends.cudnn.deterministic = True
            torch.backends.cudnn.benchmark = False
        rt.seed_everything(conf.seed)
        trainer = Trainer(conf, out, dist, list(overrides or []))
        trainer.restore()
        if dist.is_main:
            out.mkdir(parents=True, exist_ok=True)
            atomic_write_json(out / CONFIG_FILE, trainer.config_doc)
        # on resume, drop events logged after the checkpoint (every scalar is indexed by the global step)
        writer = _Writer(out / TENSORBOARD_DIR if dist.is_main else None, trainer.position.global_step + 1)
        try:
            completed = trainer.run(writer)
            result = TrainResult(out, completed, trainer.position, dict(trainer.history))
            if completed:
                if dist.is_main:
                    save_model(out / MODEL_DIR, trainer.pipeline, trainer.config_doc)
                    if conf.eval.enabled and trainer.test_set is not None:
                        result.metrics = _evaluate(trainer, result, writer)
                rt.barrier(dist)
        finally:
            writer.close()
        return result
    finally:
        rt.shutdown_distributed(dist)


def _evaluate(trainer: Trainer, result: TrainResult, writer: _Writer) -> dict[str, Any]:
    from graspkit.eval.metrics import evaluate_pipeline, flatten_metrics, format_metrics_table

    conf = trainer.conf
    metrics = evaluate_pipeline(
        trainer.pipeline, trainer.test_set, radius_px=conf.eval.radius_px, batch_size=conf.eval.batch_size,
        device=trainer.device, num_workers=conf.data.num_workers, progress=conf.progress,
    )  # fmt: skip
    value = metrics["metrics"]["overall"].get(conf.eval.objective)
    result.objective = float(value) if value is not None else math.inf
    for tag, v in flatten_metrics(metrics).items():
        if v is not None:
            writer.scalar(f"eval/{tag}", v, trainer.position.global_step)
    doc = {
        **metrics,
        "overrides": trainer.overrides,
        "objective": {"name": conf.eval.objective, "value": value},
        "training": {"stages": trainer.history, "global_step": trainer.position.global_step},
        "data": {"train": conf.data.train, "test": conf.data.test},
    }
    table = format_metrics_table(metrics)
    atomic_write_json(trainer.out / METRICS_FILE, doc)
    atomic_write_text(trainer.out / METRICS_TABLE_FILE, table + "\n")
    print(f"\nHeld-out metrics ({conf.data.test}, {metrics['n_images']} images):\n\n{table}")
    return metrics

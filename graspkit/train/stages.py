"""The training stages of a :class:`~graspkit.pipeline.GraspPipeline` (MonoGraspNet trains its three
networks separately).

* ``detector`` — the keypoint heatmap network on the images, CornerNet focal loss
  (:meth:`HeatmapDetector.loss`) against the dataset's ``batch["heatmap"]`` (Gaussian targets in the
  detector's cell convention, :mod:`graspkit.data.heatmaps`; the strides must agree).
* ``normals`` — the normal network, Bae et al.'s NLL (:meth:`LearnedNormalSource.loss`) on the
  ground-truth normal map; skipped for sources that are not trainable.
* ``dwa`` — the head (named after the paper's DWA network). A crop head trains on crops at the *ground-truth* keypoints
  (``batch["keypoints"]`` where ``batch["keypoint_mask"]``), targets ``batch["fields"]`` for the
  head's field names, L2 per field (:meth:`DWAHead.loss`). Crops are RGB ‖ normals exactly as the
  pipeline builds them (:func:`graspkit.components.crops.keypoint_crops` with the pipeline's
  ``crop`` settings); the normal channels are the ground-truth map (``dwa_normals="gt"``) or the
  frozen normal source's prediction (``"source"``); 3-channel crops when the source has none.
  A dense head (``input_kind == "image"``, :class:`~graspkit.components.dense.DenseFieldHead`)
  takes one step per image batch on the whole images (the same image ‖ normal channels) with
  its own loss (dense depth + fields at the ground-truth keypoints).

A stage's :meth:`Stage.losses` is a generator over the optimizer steps of one image batch: it
yields ``(loss, logs, n_items)`` and the trainer runs ``backward`` / ``step`` before resuming it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import torch
from torch import Tensor, nn

from graspkit.components.crops import keypoint_crops
from graspkit.core.errors import ConfigError

Batch = Mapping[str, Any]
StepOutput = tuple[Tensor, dict[str, Tensor], int]


def _has_parameters(module: nn.Module) -> bool:
    return any(p.requires_grad for p in module.parameters())


class Stage:
    """One trainable component of the pipeline and how to compute its loss on a batch."""

    name: str = ""
    unit: str = "images"  #: what ``n_items`` counts (throughput unit)
    variable_steps: bool = False  #: the number of optimizer steps per image batch depends on the batch

    def __init__(self, pipeline: nn.Module, conf: Any) -> None:
        self.pipeline = pipeline
        self.conf = conf
        self.skipped_items = 0  #: items that could not contribute (counted, never silently dropped)

    @property
    def module(self) -> nn.Module:
        raise NotImplementedError

    @property
    def images_per_batch(self) -> int:
        return int(self.conf.train.stage(self.name).batch_size)

    def skip_reason(self) -> str | None:
        """Why the stage has nothing to train (None: it has)."""
        if not hasattr(self.module, "loss") or not _has_parameters(self.module):
            return f"{type(self.module).__name__} has no trainable parameters or no loss"
        return None

    def losses(self, batch: Batch, forward: nn.Module, generator: torch.Generator, *, n_steps: int | None = None
               ) -> Iterator[StepOutput]:  # fmt: skip
        """``(loss, logs, n_items)`` per optimizer step on ``batch`` (see the module docstring)."""
        raise NotImplementedError

    def n_steps(self, batch: Batch) -> int:
        """Optimizer steps :meth:`losses` takes on ``batch`` on its own."""
        return 1


class DetectorStage(Stage):
    name = "detector"

    def __init__(self, pipeline: nn.Module, conf: Any) -> None:
        super().__init__(pipeline, conf)
        stride = getattr(pipeline.detector, "stride", None)
        if stride is not None and stride != conf.data.heatmap_stride:
            raise ConfigError(
                f"data.heatmap_stride={conf.data.heatmap_stride} differs from the detector's stride {stride}: "
                "the detector trains on the dataset's heatmaps"
            )

    @property
    def module(self) -> nn.Module:
        return self.pipeline.detector

    def losses(self, batch: Batch, forward: nn.Module, generator: torch.Generator, *, n_steps: int | None = None
               ) -> Iterator[StepOutput]:  # fmt: skip
        out = forward(batch["image"])
        terms_fn = getattr(self.module, "loss_terms", None)
        if terms_fn is None:
            loss = self.module.loss(out, batch)
            yield loss, {"loss": loss.detach()}, int(batch["image"].shape[0])
            return
        terms = terms_fn(out, batch)
        loss = sum(terms.values())
        logged = {
            "loss": loss.detach(),
            **({f"loss_{n}": v.detach() for n, v in terms.items()} if len(terms) > 1 else {}),
        }
        yield loss, logged, int(batch["image"].shape[0])


class NormalsStage(Stage):
    name = "normals"

    @property
    def module(self) -> nn.Module:
        return self.pipeline.normal_source

    def skip_reason(self) -> str | None:
        if not getattr(self.module, "trainable", False):
            return f"normal source {type(self.module).__name__} is not trainable"
        return super().skip_reason()

    def losses(self, batch: Batch, forward: nn.Module, generator: torch.Generator, *, n_steps: int | None = None
               ) -> Iterator[StepOutput]:  # fmt: skip
        out = forward({"image": batch["image"]})
        loss = self.module.loss(out, batch)
        yield loss, {"loss": loss.detach()}, int(batch["image"].shape[0])


class DWAStage(Stage):
    name = "dwa"
    variable_steps = True

    def __init__(self, pipeline: nn.Module, conf: Any) -> None:
        super().__init__(pipeline, conf)
        self.crops_per_step = int(conf.train.dwa.batch_size)
        self.normal_mode = conf.train.dwa_normals
        if conf.train.dwa.scheduler == "onecycle" and not self.dense:
            raise ConfigError(
                "train.dwa.scheduler: 'onecycle' needs a fixed number of steps per epoch, which a crop head "
                "does not have (its steps depend on the keypoints); use it with head=dense"
            )

    @property
    def unit(self) -> str:  # type: ignore[override]
        return "images" if self.dense else "crops"

    @property
    def module(self) -> nn.Module:
        return self.pipeline.head

    @property
    def images_per_batch(self) -> int:
        return int(self.conf.train.dwa.images_per_batch)

    @property
    def dense(self) -> bool:
        """The head reads whole images (:class:`~graspkit.components.dense.DenseFieldHead`): one
        step per image batch instead of one per chunk of crops."""
        head = getattr(getattr(self, "pipeline", None), "head", None)
        return getattr(head, "input_kind", "crops") == "image"

    def n_steps(self, batch: Batch) -> int:
        if self.dense:
            return 1
        k = int(batch["keypoint_mask"].sum())
        if k < 2:
            return 0
        n = -(-k // self.crops_per_step)
        return n if k // n >= 2 else max(1, k // 2)  # nearly equal chunks of >= 2 crops

    def crop_maps(self, batch: Batch) -> Tensor:
        """``(B, 3 + c, H, W)``: the image and the normal channels the crops are cut from."""
        image = batch["image"]
        source = self.pipeline.normal_source
        if "normals" not in getattr(source, "produces", ()):
            return image
        if self.normal_mode == "gt":
            normals = batch["normals"]
        else:
            with torch.no_grad():
                normals = source.predict(batch)["normals"]
        return torch.cat([image, normals.to(image.dtype)], dim=1)

    def losses(self, batch: Batch, forward: nn.Module, generator: torch.Generator, *, n_steps: int | None = None
               ) -> Iterator[StepOutput]:  # fmt: skip
        """One step per chunk of shuffled GT keypoints. ``n_steps`` (distributed runs: the maximum over
        ranks) forces the number of steps; chunks of fewer than 2 crops then run a zero-weighted
        step so every rank takes part in every gradient all-reduce."""
        from graspkit.components.heads import dwa_l2_terms

        if self.dense:
            yield from self.dense_losses(batch, forward)
            return
        mask = batch["keypoint_mask"]
        kps = batch["keypoints"][mask]
        bidx = torch.nonzero(mask, as_tuple=True)[0]
        k = int(kps.shape[0])
        steps = self.n_steps(batch) if n_steps is None else int(n_steps)
        if steps == 0:
            self.skipped_items += k
            return
        maps = self.crop_maps(batch)
        names = self.module.field_names
        targets = {n: batch["fields"][n][mask] for n in names}
        perm = torch.randperm(k, generator=generator).to(kps.device)
        crop = self.pipeline.crop
        for idx in torch.tensor_split(perm, steps):
            dummy = idx.numel() < 2
            if dummy:  # only with a forced step count: keep the collective calls in lockstep
                self.skipped_items += int(idx.numel())
                idx = perm[:1].repeat(2) if k else None
            if idx is None:
                crops = maps.new_zeros((2, maps.shape[1], crop.size, crop.size))
                tgt = {n: t.new_zeros((2, *t.shape[1:])) for n, t in targets.items()}
            else:
                crops = keypoint_crops(maps, kps[idx], bidx[idx], radius=crop.radius, out_size=crop.size,
                                       border=crop.border)  # fmt: skip
                tgt = {n: t[idx] for n, t in targets.items()}
            pred = forward(crops)
            loss = self.module.loss(pred, tgt)
            if dummy:
                yield loss * 0.0, {}, 0
                continue
            terms = {f"loss_{n}": v.detach() for n, v in dwa_l2_terms(pred, tgt).items()}
            yield loss, {"loss": loss.detach(), **terms}, int(idx.numel())

    def dense_losses(self, batch: Batch, forward: nn.Module) -> Iterator[StepOutput]:
        """One step on the whole image batch: the dense head's maps from the image (and normal
        channels, as for crops), its loss at the ground-truth keypoints and on every depth pixel."""
        from graspkit.components.dense import plane_depth_at_keypoints

        mask = batch["keypoint_mask"]
        kps = batch["keypoints"][mask].to(batch["image"].dtype)
        bidx = torch.nonzero(mask, as_tuple=True)[0]
        maps = self.crop_maps(batch)
        plane = self.pipeline.plane_depth(batch)
        out = forward(maps, plane)
        height = self.pipeline.table_height
        at_kp = plane_depth_at_keypoints(batch, kps, bidx, height=height)
        targets = {n: batch["fields"][n][mask] for n in self.module.field_names}
        terms = self.module.loss_terms(out, batch, plane, kps, bidx, targets, at_kp)
        loss = self.module.loss_from_terms(terms)
        logs = {"loss": loss.detach(), **{f"loss_{n}": v.detach() for n, v in terms.items()}}
        yield loss, logs, int(batch["image"].shape[0])


STAGES: dict[str, type[Stage]] = {"detector": DetectorStage, "normals": NormalsStage, "dwa": DWAStage}


def make_stage(name: str, pipeline: nn.Module, conf: Any) -> Stage:
    if name not in STAGES:
        raise ConfigError(f"unknown stage {name!r}; valid choices: {list(STAGES)}")
    return STAGES[name](pipeline, conf)

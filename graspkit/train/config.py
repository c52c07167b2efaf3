"""pydantic models of the ``graspkit train`` job (validated at the entry point, ``extra="forbid"``).

The composed Hydra config (``graspkit/conf/train.yaml`` + a ``preset``) has the pipeline's slots
at the top level (``representation``, ``detector``, ``normal_source``, ``head``, ``backbone``,
``crop``, ``top_k``, ``score_threshold`` — exactly :class:`~graspkit.pipeline.PipelineConfig`)
and the job's own sections ``data``, ``train``, ``eval`` plus run settings (``seed``, ``device``,
``resume``, ``output_dir``...). See :class:`TrainConfig`.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    model_validator,
)

from graspkit.config.schema import ComponentConfig
from graspkit.pipeline.pipeline import PIPELINE_HEAD_ARGS, ApproachSide, CropConfig, PipelineConfig
from graspkit.train.augment import AugmentConfig

StageName = Literal["detector", "normals", "dwa"]
STAGE_ORDER: tuple[str, ...] = ("detector", "normals", "dwa")

PIPELINE_SUPPLIED_HEAD_OPTIONS: tuple[str, ...] = PIPELINE_HEAD_ARGS
"""Head options that :meth:`GraspPipeline.from_config` passes itself (from the ``backbone`` slot, the
normal source and the representation). The ``head`` config group lists ``backbone`` and
``in_chans`` with their factory defaults, so they are removed before the pipeline is built (passing
them twice is a ``TypeError`` in ``from_config``); ``backbone_kwargs`` must be given as
``backbone.options``."""

RUN_ONLY_KEYS: tuple[str, ...] = (
    "resume",
    "progress",
    "output_dir",
    "threads",
    "device",
    "eval",
    "data.test",
    "data.num_workers",
    "train.max_steps",
    "train.checkpoint_every_n_steps",
    "train.keep_checkpoints",
)
"""Keys that may differ between an interrupted run and its resumption (everything else must agree)."""


class StageConfig(BaseModel):
    """Optimisation of one training stage.

    Attributes:
        epochs: passes over the training images (0: the stage does nothing).
        batch_size: images per optimizer step (``detector``, ``normals``); crops per step (``dwa``).
        lr: learning rate (the peak rate for ``scheduler="onecycle"``).
        optimizer: ``"adam"`` (the paper's) or ``"adamw"`` (Bae et al.'s normal network).
        weight_decay: L2 (Adam) / decoupled (AdamW) weight decay.
        betas: Adam's ``(beta1, beta2)``.
        scheduler: ``"none"``; ``"multistep"`` (``lr *= gamma`` at each epoch of ``milestones``,
            stepped per epoch, e.g. the paper's DWA ``[15, 20]``, 0.1); ``"onecycle"``
            (``torch.optim.lr_scheduler.OneCycleLR`` stepped per optimizer step, Bae et al.).
        milestones: epochs (strictly increasing) for ``"multistep"``.
        gamma: multiplicative decay for ``"multistep"``.
        div_factor, final_div_factor: OneCycle's initial ``lr / div_factor`` and final
            ``initial / final_div_factor``.
        grad_clip_norm: clip the gradient's global L2 norm to this (None: no clipping).
        warmup_steps: scale the learning rate by ``(n + 1) / warmup_steps`` on the stage's first
            ``warmup_steps`` optimizer steps ``n = 0, 1, ...`` (linear warm-up, on top of any
            scheduler; 0: none).
    """

    model_config = ConfigDict(extra="forbid")
    epochs: NonNegativeInt = 1
    batch_size: PositiveInt = 2
    lr: PositiveFloat = 1e-4
    optimizer: Literal["adam", "adamw"] = "adam"
    weight_decay: NonNegativeFloat = 0.0
    betas: tuple[float, float] = (0.9, 0.999)
    scheduler: Literal["none", "multistep", "onecycle"] = "none"
    milestones: list[PositiveInt] = Field(default_factory=list)
    gamma: float = Field(0.1, gt=0.0, le=1.0)
    div_factor: PositiveFloat = 25.0
    final_div_factor: PositiveFloat = 1e4
    grad_clip_norm: PositiveFloat | None = None
    warmup_steps: NonNegativeInt = 0

    @model_validator(mode="after")
    def _check(self) -> StageConfig:
        if any(b >= a for a, b in zip(self.milestones[1:], self.milestones)):
            raise ValueError(f"milestones must be strictly increasing, got {self.milestones}")
        if self.scheduler == "multistep" and not self.milestones:
            raise ValueError("scheduler 'multistep' needs milestones (epochs at which lr *= gamma)")
        if self.milestones and self.scheduler != "multistep":
            raise ValueError(
                f"milestones {self.milestones} are only used by scheduler 'multistep', not {self.scheduler!r}"
            )
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"betas must lie in [0, 1), got {self.betas}")
        return self


class DWAStageConfig(StageConfig):
    """The DWA stage: ``images_per_batch`` images are loaded together; their ground-truth keypoints
    are shuffled and split into nearly equal chunks of at most ``batch_size`` crops (at least 2,
    BatchNorm needs more than one sample), one optimizer step per chunk."""

    batch_size: PositiveInt = 32
    images_per_batch: PositiveInt = 8

    @model_validator(mode="after")
    def _check_dwa(self) -> DWAStageConfig:
        if self.batch_size < 2:
            raise ValueError("batch_size (crops per step) must be >= 2: BatchNorm needs more than one crop")
        return self


class TrainingConfig(BaseModel):
    """What is trained, in which order, and the run-control options.

    Attributes:
        stages: stages to run, in order (any subset of ``detector, normals, dwa``). A stage whose
            component has nothing to train (``detector=oracle``, ``normal_source`` other than
            ``learned``) is skipped and reported.
        dwa_normals: normal channels of the DWA crops during training: ``"gt"`` (the ground-truth
            normal map; MonoGraspNet trains the DWA network from normal-map inputs, and ground
            truth decouples the stage from the normal network's quality) or ``"source"`` (the
            configured normal source's output, frozen, e.g. after its own stage). At inference the
            pipeline always uses the normal source.
        init: ``slot -> saved pipeline`` (a run, model or checkpoint directory): that component's
            weights are loaded from there before training (same component and options required,
            :func:`graspkit.pipeline.checkpoint.load_component_weights`), e.g. one detector shared
            by the models with and without normals; leave its stage out of ``stages`` to keep it.
        augment: photometric augmentation of the training images of every stage
            (:mod:`graspkit.train.augment`; off by default; never applied to held-out images).
        max_steps: stop once this many optimizer steps have run in total (counted across stages
            and resumptions), after finishing the image batch that reaches it; a checkpoint is
            written and ``resume=true`` continues. None: run to the end.
        checkpoint_every_n_steps: also checkpoint every n optimizer steps (besides every epoch).
        keep_checkpoints: checkpoints kept in ``<output_dir>/checkpoints`` (the newest ones).
        val_every_n_epochs: held-out loss of the stage every n epochs (0: never).
        log_every_n_steps: TensorBoard step scalars every n steps.
        find_unused_parameters: passed to ``DistributedDataParallel``.
    """

    model_config = ConfigDict(extra="forbid")
    stages: list[StageName] = Field(default_factory=lambda: list(STAGE_ORDER))
    dwa_normals: Literal["gt", "source"] = "gt"
    detector: StageConfig = Field(default_factory=StageConfig)
    normals: StageConfig = Field(default_factory=StageConfig)
    dwa: DWAStageConfig = Field(default_factory=DWAStageConfig)
    augment: AugmentConfig = Field(default_factory=AugmentConfig)
    init: dict[Literal["detector", "normal_source", "head"], str | None] = Field(default_factory=dict)
    max_steps: PositiveInt | None = None
    checkpoint_every_n_steps: PositiveInt | None = None
    keep_checkpoints: PositiveInt = 2
    val_every_n_epochs: NonNegativeInt = 1
    log_every_n_steps: PositiveInt = 1
    find_unused_parameters: bool = False

    @model_validator(mode="after")
    def _check(self) -> TrainingConfig:
        if len(set(self.stages)) != len(self.stages):
            raise ValueError(f"stages: each stage at most once, got {self.stages}")
        both = "normals" in self.stages and "dwa" in self.stages
        if self.dwa_normals == "source" and both and self.stages.index("normals") > self.stages.index("dwa"):
            raise ValueError("stages: with dwa_normals=source the normals stage must run before dwa")
        return self

    def stage(self, name: str) -> StageConfig:
        return getattr(self, name)


class DataConfig(BaseModel):
    """Dataset roots (scene format, :mod:`graspkit.data.format`) and loading options.

    Attributes:
        train: training root, or a list of roots read as one dataset (e.g. ``data.train=[data/a,data/b]``;
            scene ids may recur across them). test: held-out root for the per-epoch loss and the final metrics
            (None: no evaluation). Relative paths resolve against the working directory.
        heatmap_stride, heatmap_radius, depth_source, verify, labels: :class:`GraspSceneDataset` options
            (the detector trains on the dataset's heatmaps: ``heatmap_stride`` must equal its stride).
        approach_side: :class:`GraspSceneDataset`'s option of the same name, for the training root only
            (``"rightward"``: one of each mirror pair of tilted approaches, so ``phi`` has one target per
            contact); the held-out root keeps every label, so its metrics compare across runs.
        depth_margin, margin_member: :class:`GraspSceneDataset`'s options, for the training root only:
            ``depth_margin=0.01`` trains on the labels whose executed grasp (the camera-side member of
            its mirror pair) still clears the objects and the table 1 cm deeper along its approach.
        num_workers: DataLoader worker processes.
    """

    model_config = ConfigDict(extra="forbid")
    train: str | list[str] = "data/familiar_seen"
    test: str | None = "data/familiar_unseen"
    heatmap_stride: PositiveInt = 4
    heatmap_radius: NonNegativeInt = 2
    depth_source: Literal["gt", "sensor"] = "gt"
    num_workers: NonNegativeInt = 0
    verify: bool = True
    labels: Literal["verified", "collision_free"] = "verified"
    approach_side: Literal["any", "rightward"] = "any"
    depth_margin: NonNegativeFloat = 0.0
    margin_member: Literal["camera", "label"] = "camera"


class EvalConfig(BaseModel):
    """Final evaluation on ``data.test`` (:func:`graspkit.eval.metrics.evaluate_pipeline`).

    Attributes:
        enabled: evaluate after training (needs ``data.test``).
        radius_px: keypoint match radius, px.
        batch_size: images per forward pass.
        objective: the overall metric :func:`train_task` returns (for sweepers; lower is better
            for errors, so a sweeper minimising it should use an error metric).
    """

    model_config = ConfigDict(extra="forbid")
    enabled: bool = True
    radius_px: NonNegativeFloat = 4.0
    batch_size: PositiveInt = 4
    objective: str = "depth_rmse_m"

    @model_validator(mode="after")
    def _check(self) -> EvalConfig:
        from graspkit.eval.metrics import METRIC_NAMES

        if self.objective not in METRIC_NAMES:
            raise ValueError(f"objective: unknown metric {self.objective!r}; valid choices: {list(METRIC_NAMES)}")
        return self


class TrainConfig(BaseModel):
    """The ``graspkit train`` job (see the module docstring).

    Attributes:
        representation, detector, normal_source, head, backbone: registered components (slots).
        crop, top_k, score_threshold, approach_side: the pipeline's settings (:class:`PipelineConfig`;
            ``approach_side=camera`` goes with a head trained with ``mirror_angles``).
        data, train, eval: see :class:`DataConfig`, :class:`TrainingConfig`, :class:`EvalConfig`.
        seed: seeds python ``random``, numpy, torch, the epoch orders and per-step RNG streams.
        device: ``"auto"`` (CUDA when present, else CPU), ``"cpu"``, ``"cuda"`` or ``"cuda:N"``.
            Under ``torchrun`` (``WORLD_SIZE > 1``) each rank uses ``cuda:LOCAL_RANK`` or the CPU.
        deterministic: ``torch.use_deterministic_algorithms(True)`` (and cuDNN determinism).
        threads: ``torch.set_num_threads`` (None: torch's default).
        resume: continue from the last checkpoint in the output directory (start afresh if there
            is none). Without it, an output directory that holds checkpoints is refused.
        progress: tqdm progress bars.
        output_dir: where everything is written; None: the Hydra job's output directory.
    """

    model_config = ConfigDict(extra="forbid")
    representation: ComponentConfig
    detector: ComponentConfig
    normal_source: ComponentConfig
    head: ComponentConfig
    backbone: ComponentConfig
    crop: CropConfig = Field(default_factory=CropConfig)
    top_k: PositiveInt = 50
    score_threshold: float = Field(0.1, ge=0.0, le=1.0)
    approach_side: ApproachSide = "predicted"
    data: DataConfig = Field(default_factory=DataConfig)
    train: TrainingConfig = Field(default_factory=TrainingConfig)
    eval: EvalConfig = Field(default_factory=EvalConfig)
    seed: int = 0
    device: str = Field("auto", pattern=r"^(auto|cpu|cuda(:\d+)?)$")
    deterministic: bool = False
    threads: PositiveInt | None = None
    resume: bool = False
    progress: bool = True
    output_dir: str | None = None

    @model_validator(mode="after")
    def _check(self) -> TrainConfig:
        for slot in ("representation", "detector", "normal_source", "head", "backbone"):
            getattr(self, slot).check(slot)
        if self.head.options.get("backbone_kwargs") not in (None, {}):
            raise ValueError("head.options.backbone_kwargs: give the backbone's options as backbone.options instead")
        return self

    def pipeline_config(self) -> PipelineConfig:
        """The :class:`PipelineConfig` to build (head options the pipeline supplies removed)."""
        head = ComponentConfig(
            name=self.head.name,
            options={k: v for k, v in self.head.options.items() if k not in PIPELINE_SUPPLIED_HEAD_OPTIONS},
        )
        return PipelineConfig(
            representation=self.representation,
            detector=self.detector,
            normal_source=self.normal_source,
            head=head,
            backbone=self.backbone,
            crop=self.crop,
            top_k=self.top_k,
            score_threshold=self.score_threshold,
            approach_side=self.approach_side,
        )

    def resume_key(self) -> dict[str, Any]:
        """The settings a resumed run must share with the interrupted one (``RUN_ONLY_KEYS`` removed)."""
        data = self.model_dump(mode="json")
        for key in RUN_ONLY_KEYS:
            node = data
            *parents, leaf = key.split(".")
            for p in parents:
                node = node.get(p, {})
            node.pop(leaf, None)
        return data

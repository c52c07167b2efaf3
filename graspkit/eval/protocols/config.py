"""The configuration of ``graspkit evaluate`` (``conf/evaluate.yaml``): :class:`EvaluateConfig` with
the single-object, clutter and analytic-check sections, and the split / material vocabularies.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, NonNegativeInt, PositiveInt, model_validator

from graspkit.config.schema import ComponentConfig
from graspkit.data.generate import CameraConfig, ConvexConfig, GenerateConfig, RenderConfig
from graspkit.eval.quality import CONTACT_TOL, GRASPNET_MUS, OPENING_MARGIN
from graspkit.sim.grasp_trial import TrialConfig

STYLE_SPLITS = ("seen", "unseen")


MATERIALS = ("normal", "reflective", "transparent")


CHALLENGING = ("reflective", "transparent")


_FELL_OFF_DEPTH = 0.02  # m below the table top: an object lower than this fell off


class SingleConfig(BaseModel):
    """Single-object protocol (module docstring). ``families`` restricts the library (``None``:
    every family of each split). ``materials``: a list (default all three classes) evaluates every
    object in each listed material its family can take (the same shape at the same poses: rows
    ``"<name> (<material>)"``), so material classes compare shape for shape and every class has a
    row; ``None`` evaluates each library object in the material the library drew for it only (as
    the paper's objects each have one)."""

    model_config = ConfigDict(extra="forbid")
    object_splits: list[Literal["familiar", "unfamiliar"]] = Field(default_factory=lambda: ["familiar", "unfamiliar"])
    style_splits: list[Literal["seen", "unseen"]] = Field(default_factory=lambda: ["seen", "unseen"])
    objects_per_family: PositiveInt = 1
    families: list[str] | None = None
    materials: list[Literal["normal", "reflective", "transparent"]] | None = Field(
        default_factory=lambda: ["normal", "reflective", "transparent"]
    )
    positions: PositiveInt = 3
    grasps_per_position: PositiveInt = 5
    placement: Literal["upright", "drop"] = "upright"
    select: Literal["top", "nearest"] = "top"

    @model_validator(mode="after")
    def _check(self) -> SingleConfig:
        from graspkit.data.objects import families_in_split

        if not self.object_splits or not self.style_splits:
            raise ValueError("object_splits and style_splits must not be empty")
        if self.families is not None:
            known = {f for s in self.object_splits for f in families_in_split(s)}
            bad = [f for f in self.families if f not in known]
            if bad:
                raise ValueError(f"families: {bad} are not in {self.object_splits} (choices: {sorted(known)})")
        return self


class ClutterConfig(BaseModel):
    """Clutter-removal protocol (module docstring); ``resettle_time`` = simulated seconds the
    remaining objects get to come to rest after each attempt; ``require_graspable``: a settled
    pile in which some object has no reachable antipodal grasp for the gripper (an upside-down
    bowl, a spoon on its back, a box on its largest face wider than the opening: the oracle's
    reachability test, :meth:`graspkit.eval.methods.OracleMethod.reachable_grasps`) is dropped
    again, at most ``max_placements`` settlings in all; the last one is kept and its ungraspable
    objects recorded. ``avoid_failed`` (m, ``0`` = off, VGN/GIGA's stateless rounds): the robot's
    memory of its failed grasps; after a failed attempt, the grasps of the next attempts whose centre
    lies within ``avoid_failed`` of a grasp that failed since the last removal are executed only
    after every other grasp of the method (:func:`graspkit.eval.protocols.trials.avoid_failed_order`),
    so a round does not spend its last attempt repeating the grasp that just failed."""

    model_config = ConfigDict(extra="forbid")
    sizes: list[PositiveInt] = Field(default_factory=lambda: [4, 5])
    scenes_per_size: NonNegativeInt = 3
    object_split: Literal["familiar", "unfamiliar"] = "familiar"
    style_split: Literal["seen", "unseen"] = "seen"
    min_challenging: NonNegativeInt = 1
    placement: Literal["drop", "upright"] = "drop"
    trials: PositiveInt = 2
    select: Literal["nearest", "top"] = "nearest"
    max_consecutive_failures: PositiveInt = 2
    resettle_time: float = Field(2.0, gt=0.0)
    require_graspable: bool = True
    max_placements: PositiveInt = 10
    avoid_failed: float = Field(0.0, ge=0.0)

    @model_validator(mode="after")
    def _check(self) -> ClutterConfig:
        if not self.sizes or min(self.sizes) < 2:
            raise ValueError(f"sizes: need clutter scenes of >= 2 objects, got {self.sizes}")
        if self.min_challenging > min(self.sizes):
            raise ValueError(f"min_challenging {self.min_challenging} exceeds the smallest scene {min(self.sizes)}")
        return self


class AnalyticConfig(BaseModel):
    """The analytic check of every executed grasp (:func:`graspkit.eval.quality.quality_score`).

    Attributes:
        opening: where the jaws start: ``"trial"`` (default) as the physics trial opens them
            (``trial.open_margin``: ``None`` = fully, else ``min(width + open_margin,
            max_width)``), so the collision test sees the hand the trial moves in; ``"width"``:
            ``min(width + opening_margin, max_width)``, the labeller's test (before 2026-12-23).
            With ``"width"``, 92 of 132 depth-sensor grasps that held in MuJoCo were rejected as
            collisions: a predicted width narrower than the object puts the jaws inside it,
            while the trial opens fully before closing. ``graspkit evaluate-scenes`` has no
            trial and always tests ``"width"``.
    """

    model_config = ConfigDict(extra="forbid")
    enabled: bool = True
    opening: Literal["trial", "width"] = "trial"
    mus: tuple[float, ...] = GRASPNET_MUS
    opening_margin: float = Field(OPENING_MARGIN, ge=0.0)
    pad_rays: tuple[PositiveInt, PositiveInt] = (3, 3)
    contact_tol: float = Field(CONTACT_TOL, ge=0.0)  # pad compliance, m (1e-5: rigid pads)


class EvaluateConfig(BaseModel):
    """``graspkit evaluate`` (``conf/evaluate.yaml``), validated at the entry point.

    Attributes:
        method: registered method (``method`` slot) and its factory options.
        models: ``method name -> model directory``, filling a null ``checkpoint`` / ``model_dir``.
        protocol: ``single``, ``clutter`` or ``both``.
        camera, render, convex, table_size: scene settings as in :class:`GenerateConfig`
            (``render.spp`` small for a CPU; the camera should match the training data's).
        trial: :class:`graspkit.sim.TrialConfig` of every physics trial.
        threads: ``torch.set_num_threads`` (``None``: leave it).
        output_dir: where results go; ``None`` = the Hydra job directory.
        rank_data: also write ``rank_data.npz``: the ranking features of every executed grasp of the
            single-object protocol with its outcome (a pipeline method only; training data of
            :mod:`graspkit.pipeline.ranking`; run it with ``single.grasps_per_position=50``,
            ``method.options.max_grasps=0`` (every grasp; a capped method is refused) and a
            ``seed`` other than the evaluation's, so the object instances differ); and with the
            clutter protocol ``rank_data_clutter.npz``: every attempt also executes all the method's
            grasps from its scene (``"every_grasp"`` of the attempt; the rounds go on unchanged).
    """

    model_config = ConfigDict(extra="forbid")
    method: ComponentConfig
    models: dict[str, str | None] = Field(default_factory=dict)
    protocol: Literal["single", "clutter", "both"] = "both"
    seed: NonNegativeInt = 0
    single: SingleConfig = Field(default_factory=SingleConfig)
    clutter: ClutterConfig = Field(default_factory=ClutterConfig)
    analytic: AnalyticConfig = Field(default_factory=AnalyticConfig)
    trial: TrialConfig = Field(default_factory=TrialConfig)
    camera: CameraConfig = Field(default_factory=CameraConfig)
    render: RenderConfig = Field(default_factory=lambda: RenderConfig(spp=16))
    convex: ConvexConfig = Field(default_factory=ConvexConfig)
    table_size: tuple[float, float] = (0.6, 0.6)
    threads: PositiveInt | None = None
    output_dir: str | None = None
    progress: bool = True
    rank_data: bool = False

    def model_post_init(self, _: Any) -> None:
        from graspkit.eval.methods import missing_model_error, model_path_option
        from graspkit.registry import get_registry

        self.method.check("method")
        unknown = sorted(set(self.models) - set(get_registry().names("method")))
        if unknown:
            raise ValueError(f"models: {unknown} are not registered methods ({get_registry().names('method')})")
        name = self.method.name
        key = model_path_option(name)
        if key is not None and self.method.options.get(key) is None and self.models.get(name) is None:
            raise ValueError(str(missing_model_error(name, key)))

    def generate_config(self, placement: str, clutter_size: int = 4, min_challenging: int = 0) -> GenerateConfig:
        """The :class:`GenerateConfig` whose scene pieces the protocols reuse."""
        return GenerateConfig(
            seed=self.seed,
            placement=placement,
            table_size=self.table_size,
            camera=self.camera,
            render=self.render,
            convex=self.convex,
            clutter_objects=(clutter_size, clutter_size),
            min_challenging=min_challenging,
            object_split=self.clutter.object_split,
            style_split=self.clutter.style_split,
            progress=False,
        )

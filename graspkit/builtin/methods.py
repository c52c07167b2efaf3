"""Built-in grasp methods for the evaluation protocols (the ``method`` slot, one Hydra option each).

Registered through the same ``graspkit_methods`` hook a third-party plugin uses; each factory takes
JSON-able keyword options (the ``method.options`` of ``conf/evaluate.yaml``) and returns a
:class:`graspkit.eval.methods.GraspMethod`. Model paths (``checkpoint``, ``model_dir``) default to
null: a null path raises a :class:`~graspkit.core.errors.ConfigError` naming the command that makes
the model (``graspkit evaluate`` fills them from ``models.<method>``).

Names (see :mod:`graspkit.eval.methods`):
    ``monograsp``: a trained MonoGraspNet pipeline (RGB).
    ``monograsp_no_normals``: a checkpoint trained with ``normal_source=none`` (the ablation).
    ``depth_sensor``: the geometric depth detector on simulated sensor depth (Contact-GraspNet row).
    ``depth_gt``: the same on exact depth (upper bound of the geometry).
    ``depth_mono``: the same on monocular depth from a trained MonoDepthNet (NeWCRFs + CGN row).
    ``oracle``: the generator's antipodal labels on the true meshes (sanity upper bound).
"""

from __future__ import annotations

from typing import Any

from graspkit.registry.hookspecs import hookimpl


def monograsp(
    checkpoint: str | None = None,
    normal_source: str | None = None,
    normal_source_options: dict[str, Any] | None = None,
    detector: str | None = None,
    oracle_fields: list[str] | None = None,
    oracle_radius: float = 4.0,
    oracle_offsets: dict[str, float] | None = None,
    oracle_depth_margin: float = 0.0,
    rank_threshold: float | None = None,
    max_grasps: int | None = None,
    use_ranker: bool | None = None,
    ladder: str | None = None,
    collision_check: str | None = None,
    approach_side: str | None = None,
    depth_cue: str | None = None,
    footprint_tolerance: float | None = None,
    device: str = "cpu",
    top_k: int | None = None,
    score_threshold: float | None = None,
    nms_kernel: int | None = None,
) -> Any:
    """Trained MonoGraspNet pipeline from ``checkpoint`` (RGB only unless a component reads more);
    ``detector=oracle``, ``normal_source=oracle``, ``oracle_fields=[d, ...]`` or ``ladder=<rung>``
    take stages from ground truth, ``oracle_offsets={d: 0.005}`` perturbs it
    (:func:`graspkit.eval.methods.load_monograsp_method`)."""
    from graspkit.eval.methods import load_monograsp_method

    return load_monograsp_method(
        checkpoint,
        name="monograsp",
        normal_source=normal_source,
        normal_source_options=normal_source_options,
        detector=detector,
        oracle_fields=oracle_fields,
        oracle_radius=oracle_radius,
        oracle_offsets=oracle_offsets,
        oracle_depth_margin=oracle_depth_margin,
        rank_threshold=rank_threshold,
        max_grasps=max_grasps,
        use_ranker=use_ranker,
        ladder=ladder,
        collision_check=collision_check,
        approach_side=approach_side,
        depth_cue=depth_cue,
        footprint_tolerance=footprint_tolerance,
        device=device,
        top_k=top_k,
        score_threshold=score_threshold,
        nms_kernel=nms_kernel,
    )


def monograsp_no_normals(
    checkpoint: str | None = None,
    detector: str | None = None,
    oracle_fields: list[str] | None = None,
    oracle_radius: float = 4.0,
    oracle_offsets: dict[str, float] | None = None,
    oracle_depth_margin: float = 0.0,
    rank_threshold: float | None = None,
    max_grasps: int | None = None,
    use_ranker: bool | None = None,
    ladder: str | None = None,
    collision_check: str | None = None,
    approach_side: str | None = None,
    depth_cue: str | None = None,
    footprint_tolerance: float | None = None,
    device: str = "cpu",
    top_k: int | None = None,
    score_threshold: float | None = None,
    nms_kernel: int | None = None,
) -> Any:
    """MonoGraspNet trained without normals (``normal_source=none``): the normals ablation; the
    ground-truth options as for ``monograsp`` (``n_x`` is a head field here)."""
    from graspkit.eval.methods import load_monograsp_method

    return load_monograsp_method(
        checkpoint,
        name="monograsp_no_normals",
        detector=detector,
        oracle_fields=oracle_fields,
        oracle_radius=oracle_radius,
        oracle_offsets=oracle_offsets,
        oracle_depth_margin=oracle_depth_margin,
        rank_threshold=rank_threshold,
        max_grasps=max_grasps,
        use_ranker=use_ranker,
        ladder=ladder,
        collision_check=collision_check,
        approach_side=approach_side,
        depth_cue=depth_cue,
        footprint_tolerance=footprint_tolerance,
        require_no_normals=True,
        device=device,
        top_k=top_k,
        score_threshold=score_threshold,
        nms_kernel=nms_kernel,
    )


def _depth(name: str, source: str, seed: int, options: dict[str, Any] | None, mono_model: Any = None) -> Any:
    from graspkit.baselines.depth_grasps import DepthGraspPipeline
    from graspkit.eval.methods import DepthBaselineMethod

    pipe = DepthGraspPipeline(source, mono_model=mono_model, seed=seed, **dict(options or {}))
    return DepthBaselineMethod(pipe, name=name, info={"seed": seed, "detector_options": dict(options or {})})


def depth_sensor(seed: int = 0, detector_options: dict[str, Any] | None = None) -> Any:
    """Geometric antipodal detector on simulated sensor depth (the Contact-GraspNet row)."""
    return _depth("depth_sensor", "sensor", seed, detector_options)


def depth_gt(seed: int = 0, detector_options: dict[str, Any] | None = None) -> Any:
    """Geometric antipodal detector on exact (ground-truth) depth: an upper bound of the geometry."""
    return _depth("depth_gt", "gt", seed, detector_options)


def depth_mono(
    model_dir: str | None = None, seed: int = 0, device: str = "cpu", detector_options: dict[str, Any] | None = None
) -> Any:
    """Geometric detector on depth from a trained monocular depth net (the NeWCRFs + CGN row)."""
    from graspkit.eval.methods import missing_model_error

    if model_dir is None:
        raise missing_model_error("depth_mono", "model_dir")
    from graspkit.baselines.mono_depth import load_mono_depth

    method = _depth("depth_mono", "mono", seed, detector_options, mono_model=load_mono_depth(model_dir, device=device))
    method.info["model_dir"] = model_dir
    return method


def oracle(
    n_samples: int = 300,
    mu: float = 0.5,
    n_rotations: int = 8,
    opening_margin: float = 0.01,
    pregrasp_offset: float = 0.05,
    open_width: float | None = None,
    approach_checks: int = 3,
    max_grasps: int = 100,
    seed: int = 0,
    verify: bool = True,
    verify_budget: int = 60,
    verify_until: int = 10,
    max_approach_up_deg: float | None = 0.0,
    depth_margin: float = 0.0,
) -> Any:
    """Antipodal labels on the true meshes, reachable by the trial's approach and (``verify``)
    physics-verified on the isolated object (sanity upper bound); see :class:`OracleSettings`."""
    from graspkit.eval.methods import OracleMethod, OracleSettings

    return OracleMethod(
        OracleSettings(
            n_samples=n_samples,
            mu=mu,
            n_rotations=n_rotations,
            opening_margin=opening_margin,
            pregrasp_offset=pregrasp_offset,
            open_width=open_width,
            approach_checks=approach_checks,
            max_grasps=max_grasps,
            seed=seed,
            verify=verify,
            verify_budget=verify_budget,
            verify_until=verify_until,
            max_approach_up_deg=max_approach_up_deg,
            depth_margin=depth_margin,
        )
    )


@hookimpl
def graspkit_methods() -> dict[str, Any]:
    return {
        "monograsp": monograsp,
        "monograsp_no_normals": monograsp_no_normals,
        "depth_sensor": depth_sensor,
        "depth_gt": depth_gt,
        "depth_mono": depth_mono,
        "oracle": oracle,
    }

"""Built-in comparison baselines: depth-based grasp pipelines (MonoGraspNet's comparison rows).

Not wired yet: this module implements a ``graspkit_baselines`` hook that has no specification in
:mod:`graspkit.registry.hookspecs` (pluggy accepts an implementation without a spec; the registry
builds no table for it). Wiring it means adding, in ``hookspecs``::

    @hookspec
    def graspkit_baselines() -> Mapping[str, Factory]:
        \"\"\"Complete grasp pipelines compared against (batch -> ``predict(batch)`` with ``.grasps``).\"\"\"

plus ``"baseline": "graspkit_baselines"`` in ``SLOT_HOOKS`` and this module in
``BUILTIN_MODULES``. Each factory takes JSON-able keyword options (a Hydra config group's
``options``) and returns an object with ``predict(batch)`` whose ``.grasps`` are ``B`` scored
GraspSets in the base frame, like :meth:`graspkit.pipeline.GraspPipeline.predict`.

Names:
    ``depth_antipodal``: :class:`~graspkit.baselines.depth_grasps.DepthAntipodalDetector` on the
        simulated sensor depth (stands in for depth-based Contact-GraspNet).
    ``depth_antipodal_gt``: the same on ground-truth depth (an upper bound of the geometry).
    ``mono_depth_antipodal``: on depth predicted by a trained
        :class:`~graspkit.baselines.mono_depth.MonoDepthNet` (stands in for NeWCRFs + Contact-GraspNet);
        option ``model_dir`` (required) is a folder written by ``train_mono_depth``.
"""

from __future__ import annotations

from typing import Any

from graspkit.registry.hookspecs import hookimpl


def depth_antipodal(seed: int = 0, **detector_options: Any) -> Any:
    """Geometric antipodal detector on the simulated sensor depth (Contact-GraspNet stand-in)."""
    from graspkit.baselines.depth_grasps import DepthGraspPipeline

    return DepthGraspPipeline("sensor", seed=seed, **detector_options)


def depth_antipodal_gt(seed: int = 0, **detector_options: Any) -> Any:
    """Geometric antipodal detector on ground-truth depth (upper bound)."""
    from graspkit.baselines.depth_grasps import DepthGraspPipeline

    return DepthGraspPipeline("gt", seed=seed, **detector_options)


def mono_depth_antipodal(model_dir: str, seed: int = 0, device: str = "cpu", **detector_options: Any) -> Any:
    """Geometric antipodal detector on monocular depth from a trained MonoDepthNet (NeWCRFs stand-in)."""
    from graspkit.baselines.depth_grasps import DepthGraspPipeline
    from graspkit.baselines.mono_depth import load_mono_depth

    model = load_mono_depth(model_dir, device=device)
    return DepthGraspPipeline("mono", mono_model=model, seed=seed, **detector_options)


@hookimpl
def graspkit_baselines() -> dict[str, Any]:
    return {
        "depth_antipodal": depth_antipodal,
        "depth_antipodal_gt": depth_antipodal_gt,
        "mono_depth_antipodal": mono_depth_antipodal,
    }

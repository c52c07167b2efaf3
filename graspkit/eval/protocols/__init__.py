"""MonoGraspNet's experimental protocols in simulation, and the ``graspkit evaluate`` app.

Both protocols generate their scenes on the fly with the generator's own pieces
(:mod:`graspkit.data.generate`: object library, MuJoCo settling, table, renderer inputs), render
them (:func:`graspkit.render.render`: path-traced RGB with exact depth / normals / instances, and
:func:`graspkit.render.simulate_sensor_depth`), hand the method only the inputs it consumes
(:func:`observation_batch`), and execute its grasps in MuJoCo (:class:`graspkit.sim.GraspTrialSim`,
every trial from the same initial scene). Each executed grasp also gets the analytic check of
:func:`graspkit.eval.quality.quality_score` (collision, both jaws on one object, force closure over
the ``mu`` sweep) stored next to the physics outcome.

**Single object** (:func:`run_single_protocol`; the paper's "success rate over 15 grasps, object at
3 random positions", familiar / unfamiliar objects x seen / unseen scenes):
for every object of :func:`graspkit.data.objects.object_library` of each object split
(``objects_per_family`` per family) and every style split, the object is placed at ``positions``
random poses (``upright`` with a random yaw, or ``drop``-settled), one view is rendered from a
hemisphere camera looking at it with a style drawn from the split, the method predicts, and its first
``grasps_per_position`` grasps (``select=top``: best first; ``nearest``: nearest to the camera first)
are executed. If the method returns fewer, each missing grasp is a failed trial (outcome
``"missing"``): success rate = successes / (``positions`` x ``grasps_per_position``), 15 by default.
Positions and cameras depend on ``(seed, object, position)`` only, not on the style split, so seen and
unseen scenes are *paired* (same poses and viewpoints, different tables and lights).

**Clutter removal** (:func:`run_clutter_protocol`; 4- and 5-object scenes with at least
``min_challenging`` transparent / reflective objects, ``trials`` rounds per scene, VGN/GIGA's round
rules): the objects of a scene (:func:`graspkit.data.generate.choose_objects`) are settled anew for
each trial round (the same objects re-arranged). Loop: render the current scene from the round's
camera, predict, execute one grasp (``select=nearest``: the grasp whose centre is nearest the camera,
as in the paper; ``top``: the best-scored); on success the lifted object (the trial's target) is
removed; the remaining objects are then let come to rest from where the trial left them (objects that
fell off the table leave the scene and are not counted as removed). A round ends when the table is
cleared, the method returns no grasp, or after ``max_consecutive_failures`` (2) failures in a row.
Completion rate = removed / initial objects. The rounds are stateless by default, as VGN/GIGA's:
the method sees only the current image, so after a failure it may choose the same grasp again;
``avoid_failed`` (m) gives the robot a memory of its failed grasps since the last removal, and
grasps within that distance of one are executed only after all others
(:func:`avoid_failed_order`).

Determinism: every random draw comes from ``numpy.random.default_rng([seed, crc32(tag)...])`` of the
cell (:func:`cell_rng`), so a cell is a function of the config and its keys, whatever else runs; each
cell's record holds its exact settings (poses, camera, style, seeds).

Frames and units: world = base frame (z up, table top ``z = 0``), metres; camera OpenCV.

Modules (one concern each; import from here, the package):

* :mod:`~graspkit.eval.protocols.config`: :class:`EvaluateConfig` and its sections;
* :mod:`~graspkit.eval.protocols.scenes`: per-cell generators, scene set-up, rendering, the
  method's inputs;
* :mod:`~graspkit.eval.protocols.trials`: grasp order, MuJoCo trials with the analytic check,
  re-settling;
* :mod:`~graspkit.eval.protocols.single`, :mod:`~graspkit.eval.protocols.clutter`: the two protocols;
* :mod:`~graspkit.eval.protocols.summary`: the metrics of the records;
* :mod:`~graspkit.eval.protocols.app`: :func:`run_evaluation`, the ``graspkit evaluate`` task,
  ``python -m graspkit.eval.protocols``.
"""

from graspkit.eval.protocols.app import evaluate_task, main, objective, run_evaluation
from graspkit.eval.protocols.clutter import run_clutter_protocol, run_clutter_round
from graspkit.eval.protocols.config import (
    CHALLENGING,
    MATERIALS,
    STYLE_SPLITS,
    AnalyticConfig,
    ClutterConfig,
    EvaluateConfig,
    SingleConfig,
)
from graspkit.eval.protocols.scenes import Observation, SceneSetup, cell_rng, observation_batch, observe
from graspkit.eval.protocols.single import run_single_protocol
from graspkit.eval.protocols.summary import analytic_agreement, summarize
from graspkit.eval.protocols.trials import MISSING, avoid_failed_order, execute_grasps, grasp_order

__all__ = [
    "CHALLENGING",
    "MATERIALS",
    "MISSING",
    "STYLE_SPLITS",
    "AnalyticConfig",
    "ClutterConfig",
    "EvaluateConfig",
    "Observation",
    "SceneSetup",
    "SingleConfig",
    "analytic_agreement",
    "avoid_failed_order",
    "cell_rng",
    "evaluate_task",
    "execute_grasps",
    "grasp_order",
    "main",
    "objective",
    "observation_batch",
    "observe",
    "run_clutter_protocol",
    "run_clutter_round",
    "run_evaluation",
    "run_single_protocol",
    "summarize",
]

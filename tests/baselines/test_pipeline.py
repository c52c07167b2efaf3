"""DepthGraspPipeline on generated scenes (sensor / gt / mono depth) and the baseline plugin module."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspkit.baselines.depth_grasps import DepthAntipodalDetector, DepthGraspPipeline, DepthPrediction
from graspkit.baselines.mono_depth import MonoDepthConfig, MonoDepthNet, save_mono_depth
from graspkit.core.errors import ConfigError, FieldError
from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
from graspkit.data.format import list_scenes, load_scene

LIGHT = MonoDepthConfig(backbone="mobilenetv3_small_050")


def _batch(root: str, depth_source: str) -> dict:
    ds = GraspSceneDataset(root, depth_source=depth_source)
    return collate_grasp_scenes([ds[i] for i in range(len(ds))])


@pytest.fixture(scope="module")
def gt_batch(tiny_dataset):
    return _batch(tiny_dataset, "gt")


@pytest.fixture(scope="module")
def sensor_batch(tiny_dataset):
    return _batch(tiny_dataset, "sensor")


@pytest.fixture(scope="module")
def mono_net():
    torch.manual_seed(0)
    return MonoDepthNet(LIGHT).eval()


def test_prediction_matches_the_detector_image_by_image(gt_batch):
    pipe = DepthGraspPipeline("gt", n_samples=300, seed=3)
    pred = pipe.predict(gt_batch)
    assert isinstance(pred, DepthPrediction)
    B = gt_batch["image"].shape[0]
    assert len(pred.grasps) == len(pred.keypoints) == len(pred.dropped) == len(pred.stats) == B
    assert pred.depth.shape == gt_batch["depth"].shape and pred.normals is None and pred.fields == [{}] * B
    det = DepthAntipodalDetector(n_samples=300)
    for b in range(B):
        direct = det.detect(gt_batch["depth"][b, 0].numpy(), gt_batch["K"][b], gt_batch["T_base_from_cam"][b], seed=3)
        g = pred.grasps[b]
        assert g.frame == "base" and len(g) == len(direct)
        np.testing.assert_array_equal(g.poses, direct.poses)
        np.testing.assert_array_equal(g.scores, direct.scores)
        assert (np.diff(g.scores) <= 0).all()
        # the keypoints are P1 projected: the camera ray through each keypoint passes through P1
        T_cam_from_base = np.linalg.inv(gt_batch["T_base_from_cam"][b].numpy())
        p1 = g.contacts[:, 0] @ T_cam_from_base[:3, :3].T + T_cam_from_base[:3, 3]
        K = gt_batch["K"][b].numpy()
        uv1 = np.column_stack([pred.keypoints[b].double().numpy(), np.ones(len(g))])
        rays = uv1 @ np.linalg.inv(K).T
        np.testing.assert_allclose(rays * p1[:, 2:3], p1, atol=1e-5)
        s = pred.stats[b]
        # every rejection counted: contact pairs up to the width test, then grasp candidates
        assert all(v >= 0 for v in pred.dropped[b].values())
        assert sum(pred.dropped[b].values()) == (s.n_samples - s.n_width_ok) + (s.n_candidates - s.n_returned)
    assert sum(len(g) for g in pred.grasps) > 0
    assert [len(g) for g in pipe.predict_grasps(gt_batch)] == [len(g) for g in pred.grasps]


def test_transparent_objects_get_grasps_from_gt_depth_but_not_from_the_sensor(tiny_dataset, gt_batch, sensor_batch):
    materials = [load_scene(p).manifest.objects[0].material for p in list_scenes(tiny_dataset)]
    if "transparent" not in materials:
        pytest.skip(f"the generated scenes have no transparent object ({materials})")
    b = materials.index("transparent")
    gt = DepthGraspPipeline("gt").predict(gt_batch)
    sensor = DepthGraspPipeline("sensor").predict(sensor_batch)
    assert len(gt.grasps[b]) > 0  # the geometry allows grasps ...
    assert len(sensor.grasps[b]) == 0  # ... but the sensor sees the table through the glass
    assert sensor.stats[b].n_table > 0.95 * sensor.stats[b].n_points


def test_sensor_depth_key_is_preferred_and_declared_sources_are_checked(gt_batch):
    batch = dict(gt_batch)
    batch["sensor_depth"] = torch.zeros_like(batch["depth"])
    pred = DepthGraspPipeline("sensor").predict(batch)
    assert float(pred.depth.abs().max()) == 0.0 and all(len(g) == 0 for g in pred.grasps)
    batch["depth_source"] = ["gt"] * batch["depth"].shape[0]
    with pytest.raises(FieldError, match="not 'sensor'"):
        DepthGraspPipeline("sensor").predict(batch)
    assert DepthGraspPipeline("gt", n_samples=50).predict(batch).depth.shape == batch["depth"].shape


def test_mono_pipeline_runs_on_predicted_depth(gt_batch, mono_net):
    pipe = DepthGraspPipeline("mono", mono_model=mono_net, n_samples=100)
    batch = {k: gt_batch[k] for k in ("image", "K", "T_base_from_cam")}  # no depth needed
    pred = pipe.predict(batch)
    B, _, H, W = gt_batch["image"].shape
    assert pred.depth.shape == (B, 1, H, W)
    assert float(pred.depth.min()) > LIGHT.min_depth and float(pred.depth.max()) < LIGHT.max_depth
    assert len(pred.grasps) == B and all(g.frame == "base" for g in pred.grasps)


def test_pipeline_bad_arguments_and_batches(gt_batch, mono_net):
    with pytest.raises(ConfigError):
        DepthGraspPipeline("stereo")
    with pytest.raises(ConfigError, match="needs mono_model"):
        DepthGraspPipeline("mono")
    with pytest.raises(ConfigError):
        DepthGraspPipeline("sensor", mono_model=mono_net)
    with pytest.raises(ConfigError):
        DepthGraspPipeline("gt", detector=DepthAntipodalDetector(), n_samples=3)
    with pytest.raises(ConfigError):
        DepthGraspPipeline("gt", seed=0.5)
    with pytest.raises(ConfigError):
        DepthGraspPipeline("gt", no_such_option=1)
    pipe = DepthGraspPipeline("gt")
    with pytest.raises(FieldError, match="'K'"):
        pipe.predict({"depth": gt_batch["depth"], "T_base_from_cam": gt_batch["T_base_from_cam"]})
    with pytest.raises(FieldError, match=r"torch\.Tensor"):
        pipe.predict({**gt_batch, "depth": [[0.0]]})
    with pytest.raises(FieldError):
        pipe.predict([gt_batch])


def test_registered_methods_build_the_baselines(tmp_path, mono_net):
    from graspkit.registry import get_registry

    reg = get_registry()
    sensor = reg.create("method", "depth_sensor", seed=3)
    assert sensor.pipeline.depth_source == "sensor" and "sensor_depth" in sensor.consumes
    assert reg.create("method", "depth_gt").pipeline.depth_source == "gt"
    save_mono_depth(mono_net, tmp_path / "mono")
    mono = reg.create("method", "depth_mono", model_dir=str(tmp_path / "mono"))
    assert mono.pipeline.depth_source == "mono"
    x = torch.rand(1, 3, 32, 48)
    with torch.no_grad():
        torch.testing.assert_close(mono.pipeline.mono_model(x), mono_net(x), rtol=0, atol=0)


def test_package_exports_resolve_lazily():
    import graspkit.baselines as pkg

    for name in pkg.__all__:
        assert getattr(pkg, name).__name__ == name
    assert pkg.DepthGraspPipeline is DepthGraspPipeline
    with pytest.raises(AttributeError):
        pkg.no_such_name  # noqa: B018

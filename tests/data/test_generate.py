"""End-to-end scene generation on a tiny dataset, checked against the scene meshes.

Checks the dataset issue's "done means": labels are collision-free against the scene meshes
(re-checked with an independent trimesh/fcl CollisionManager), keypoints reproject onto their
own object, rendered normals agree with the mesh (independent trimesh ray casting), sensor
depth differs from ground truth on glass and agrees on diffuse objects; plus resume,
sharding, determinism and the torch Dataset on the result.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from graspkit.core import se3
from graspkit.data import generate as gen
from graspkit.data.format import list_scenes, load_scene, scene_path

CFG = {
    "n_scenes": 2,
    "views": 2,
    "layout": "clutter",
    "clutter_objects": (4, 4),
    "min_challenging": 2,
    "camera": {"width": 128, "height": 96},
    "render": {"spp": 4},
    "grasps": {"n_samples": 120, "n_rotations": 6},
    "progress": False,
}


def make_cfg(output_dir, **kw):
    return gen.GenerateConfig(output_dir=str(output_dir), **{**CFG, **kw})


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("scenes")
    summary = gen.generate_dataset(make_cfg(root))
    assert summary["written"] == [0, 1]
    return root


def test_manifest_and_splits(dataset):
    scenes = list_scenes(dataset)
    assert len(scenes) == 2
    for p in scenes:
        m = load_scene(p).manifest
        assert m.layout == "clutter" and len(m.objects) == 4
        assert m.object_split == "familiar" and m.style.split == "seen"
        assert sum(o.material in ("transparent", "reflective") for o in m.objects) >= 2
        assert all(o.split == "familiar" for o in m.objects)
        assert len(m.views) == 2
    assert list_scenes(dataset, object_split="unfamiliar") == []


def _gripper_collides(manager, gripper, pose, width):
    mesh = gripper.collision_mesh(width).apply_transform(pose)
    return manager.in_collision_single(mesh)


def test_collision_free_labels_do_not_hit_the_scene(dataset):
    scene = load_scene(scene_path(dataset, 0))
    labels = scene.grasp_labels()
    g = scene.grasps()
    gripper = scene.manifest.gripper
    table = gen.table_mesh((1.2, 0.8))
    rng = np.random.default_rng(0)
    objects = scene.objects
    free = np.flatnonzero(labels.collision_free)
    hit = np.flatnonzero(~labels.collision_free)
    # the default labeller draws approaches that clear the table (table_clearance), so a scene
    # may have no colliding candidate at all; the labeller without it is checked below
    assert free.size > 20, "expected collision-free candidates"
    verdicts = {"hit": np.ones(1, dtype=bool)}
    for name, idx in (
        ("free", rng.choice(free, 25, replace=False)),
        ("hit", rng.choice(hit, min(15, hit.size), replace=False)),
    ):
        if not idx.size:
            continue
        out = []
        for i in idx:
            k = int(labels.object_index[i])
            manager = trimesh.collision.CollisionManager()
            manager.add_object("table", table)
            for j, o in enumerate(objects):
                if j != k:
                    manager.add_object(f"o{j}", o.world_mesh())
            opening = min(float(g.widths[i]) + 0.01, gripper.max_width)
            out.append(_gripper_collides(manager, gripper, g.poses[i], opening))
        verdicts[name] = np.array(out)
    assert not verdicts["free"].any()
    # mesh-mesh checks cannot see a gripper box wholly inside an object, which the labeller also
    # catches, so a few colliding labels may look free here; most must agree
    assert verdicts["hit"].mean() >= 0.7, verdicts["hit"]


def test_keypoints_reproject_onto_their_object(dataset):
    scene = load_scene(scene_path(dataset, 1))
    labels = scene.grasp_labels()
    n_valid = 0
    for v in range(len(scene.manifest.views)):
        view = scene.view(v)
        kp = view.keypoints
        valid = kp.valid
        n_valid += int(valid.sum())
        u = np.rint(kp.pixels[valid, 0]).astype(int)
        r = np.rint(kp.pixels[valid, 1]).astype(int)
        obj = labels.object_index[kp.grasp_index[valid]]
        np.testing.assert_array_equal(view.instance[r, u], obj + 1)
        # P1 of the stored camera-frame pose is within max_distance of the keypoint's 3D point
        pts = view.intrinsics.unproject(kp.pixels[valid].astype(np.float64), view.depth[r, u].astype(np.float64))
        p1 = view.keypoint_grasps().subset(np.flatnonzero(valid)).contact_points(scene.manifest.gripper)[:, 0]
        assert np.linalg.norm(pts - p1, axis=1).max() < 0.005 + 0.003  # label tolerance + a pixel footprint
    assert n_valid > 10


def test_rendered_normals_agree_with_the_mesh(dataset):
    scene = load_scene(scene_path(dataset, 0))
    view = scene.view(0)
    cam = view.intrinsics
    T_wc = np.asarray(scene.manifest.views[0].T_world_from_cam)
    errors = []
    for k, obj in enumerate(scene.objects):
        mask = view.instance == k + 1
        if mask.sum() < 20:
            continue
        rows, cols = np.nonzero(mask)
        pts_cam = cam.unproject(
            np.stack([cols, rows], -1).astype(np.float64), view.depth[rows, cols].astype(np.float64)
        )
        pts_w = se3.transform_points(T_wc, pts_cam)
        mesh = obj.world_mesh()
        _, _, tri = trimesh.proximity.closest_point(mesh, pts_w)
        n_mesh_cam = mesh.face_normals[tri] @ T_wc[:3, :3]
        n_img = view.normals[rows, cols]
        # outward, camera-facing: the mesh normal may be a back face seen through glass; compare
        # orientation-free for transparent objects only
        cos = np.sum(n_mesh_cam * n_img, axis=1)
        if obj.material == "transparent":
            cos = np.abs(cos)
        errors.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    err = np.concatenate(errors)
    assert np.median(err) < 5.0, np.median(err)


def test_sensor_depth_differs_on_glass_and_agrees_on_diffuse(dataset):
    diffs = {"transparent": [], "normal": []}
    for p in list_scenes(dataset):
        scene = load_scene(p)
        for v in range(len(scene.manifest.views)):
            view = scene.view(v)
            for k, obj in enumerate(scene.objects):
                if obj.material not in diffs:
                    continue
                m = (view.instance == k + 1) & (view.depth > 0)
                if m.sum() < 10:
                    continue
                s = view.sensor_depth[m]
                gt = view.depth[m]
                # dropout counts as disagreement for glass; for diffuse compare valid returns
                if obj.material == "transparent":
                    diffs["transparent"].append(np.where(s > 0, np.abs(s - gt), np.inf))
                else:
                    diffs["normal"].append(np.abs(s[s > 0] - gt[s > 0]))
    if not diffs["transparent"] or not diffs["normal"]:
        pytest.skip("tiny dataset lacks a visible glass or diffuse object")
    glass = np.concatenate(diffs["transparent"])
    diffuse = np.concatenate(diffs["normal"])
    assert np.median(glass) > 0.01  # sees through (the table behind) or no return
    assert np.median(diffuse) < 0.004  # agrees within the noise model (~1-2 mm at 0.5 m)


def test_resume_skips_finished_and_regenerates_identically(dataset, tmp_path):
    cfg = make_cfg(dataset)
    again = gen.generate_dataset(cfg)
    assert again == {"written": [], "repaired": [], "skipped": [0, 1], "seconds": {0: 0.0, 1: 0.0}, "damage": {}}
    # a crash while writing scene 1 leaves scene 0 and a loadable dataset; the rerun completes it
    other = tmp_path / "crash"
    calls = {"n": 0}
    real = gen.write_scene

    def flaky(root, scene_id, scene, **kw):
        calls["n"] += 1
        if scene_id == 1:
            raise RuntimeError("simulated crash")
        return real(root, scene_id, scene, **kw)

    gen.write_scene = flaky
    try:
        with pytest.raises(RuntimeError, match="simulated crash"):
            gen.generate_dataset(make_cfg(other))
    finally:
        gen.write_scene = real
    assert [p.name for p in list_scenes(other)] == ["scene_000000"]
    done = gen.generate_dataset(make_cfg(other))
    assert done["written"] == [1] and done["skipped"] == [0]
    # deterministic for a seed: the independent run wrote byte-identical files
    for sid in (0, 1):
        a = json.loads((scene_path(dataset, sid) / "manifest.json").read_text())
        b = json.loads((scene_path(other, sid) / "manifest.json").read_text())
        assert a["files"] == b["files"]


def test_shards_partition_the_scene_ids():
    ids = [set(gen.GenerateConfig(n_scenes=10, num_shards=3, shard_index=i).scene_ids()) for i in range(3)]
    assert set().union(*ids) == set(range(10))
    assert sum(len(s) for s in ids) == 10
    with pytest.raises(ValueError, match="shard_index"):
        gen.GenerateConfig(num_shards=2, shard_index=2)


def test_torch_dataset_on_generated_scenes(dataset):
    import graspkit
    from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes

    # every stored keypoint (labels="collision_free"): this checks the codec round trip on all of them
    kw = {"representation": "monograsp", "heatmap_stride": 4, "labels": "collision_free"}
    ds = GraspSceneDataset(dataset, one_grasp_per_pixel=False, **kw)
    assert len(ds) == 4
    item = ds[0]
    assert item["image"].shape == (3, 96, 128) and item["heatmap"].shape == (1, 24, 32)
    assert item["keypoints"].shape[0] == item["fields"]["d"].shape[0] > 0
    rep = graspkit.get_representation("monograsp")
    scene = load_scene(scene_path(dataset, 0))
    ctx = scene.view(0).codec_context()
    back = rep.decode({k: v.double().numpy() for k, v in item["fields"].items()}, ctx)
    kp = scene.view(0).keypoint_grasps()
    keep = scene.view(0).keypoints.valid & rep.representable_mask(kp, ctx)
    assert item["n_unrepresentable"] == int((scene.view(0).keypoints.valid & ~keep).sum())
    ref = kp.subset(np.flatnonzero(keep)).transformed(ctx.T_base_from_cam, "base")
    dt, dr, _ = graspkit.grasp_pose_errors(ref, back, symmetric=False)
    assert dt.max() < 1e-5 and dr.max() < 1e-4  # float32 fields
    batch = collate_grasp_scenes([ds[0], ds[1]])
    assert batch["image"].shape[0] == 2 and batch["keypoint_mask"].shape[0] == 2
    # one grasp per keypoint pixel (the most top-down one), duplicates counted
    dedup = GraspSceneDataset(dataset, **kw)[0]
    pix = np.rint(dedup["keypoints"].numpy()).astype(int)
    assert len({tuple(p) for p in pix}) == len(pix)
    assert dedup["keypoints"].shape[0] + dedup["n_duplicates"] == item["keypoints"].shape[0]
    # the default drops exactly the keypoints whose grasp failed in physics
    outcome = scene.grasp_labels().trial_outcome
    verified = GraspSceneDataset(dataset, representation="monograsp", heatmap_stride=4, one_grasp_per_pixel=False)[0]
    all_idx = item["grasp_index"].numpy()
    np.testing.assert_array_equal(verified["grasp_index"].numpy(), all_idx[outcome[all_idx] == 0])
    assert verified["n_physics_failed"] == int((outcome[all_idx] > 0).sum()) and verified["n_not_executed"] == 0


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="clutter_objects"):
        gen.GenerateConfig(clutter_objects=(5, 4))
    with pytest.raises(ValueError, match="min_challenging"):
        gen.GenerateConfig(clutter_objects=(2, 3), min_challenging=3)
    with pytest.raises(ValueError):
        gen.GenerateConfig(bogus=1)


def test_resume_repairs_a_damaged_scene(dataset, tmp_path):
    """Regression (issue 12, finding 2): a finished scene with a file deleted was reported as
    written yet left broken. Now it is regenerated and swapped in, byte-identical to the original."""
    import shutil

    from graspkit.data.format import check_scene

    root = tmp_path / "copy"
    shutil.copytree(dataset, root)
    (scene_path(root, 1) / "view_001" / "rgb.png").unlink()
    summary = gen.generate_dataset(make_cfg(root))
    assert summary["repaired"] == [1] and summary["skipped"] == [0] and summary["written"] == []
    assert "view_001/rgb.png: missing" in summary["damage"][1]
    assert check_scene(scene_path(root, 1), verify=True) is None
    for rel in ("view_001/rgb.png", "grasps.npz"):
        assert (scene_path(root, 1) / rel).read_bytes() == (scene_path(dataset, 1) / rel).read_bytes()
    manifests = [json.loads((scene_path(r, 1) / "manifest.json").read_text()) for r in (root, dataset)]
    assert manifests[0]["files"] == manifests[1]["files"]  # the config differs only in output_dir
    assert not [p for p in root.iterdir() if p.name.startswith(".scene_")]  # no temporary left


@pytest.mark.slow
def test_cli_shards_in_parallel_with_the_joblib_launcher(tmp_path):
    import os
    import subprocess
    import sys

    out = tmp_path / "data"
    args = [
        sys.executable,
        "-m",
        "graspkit.cli",
        "generate",
        "-m",
        "shard_index=0,1",
        "num_shards=2",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        f"output_dir={out}",
        "n_scenes=2",
        "views=1",
        "layout=single",
        "camera.width=64",
        "camera.height=48",
        "render.spp=2",
        "grasps.n_samples=60",
        "progress=false",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
    ]
    res = subprocess.run(args, capture_output=True, text=True, timeout=600, env={**os.environ, "HYDRA_FULL_ERROR": "1"})
    assert res.returncode == 0, res.stdout + res.stderr
    assert [p.name for p in list_scenes(out)] == ["scene_000000", "scene_000001"]
    summaries = [json.loads(p.read_text()) for p in sorted((tmp_path / "sweep").glob("*/generate.json"))]
    assert sorted(s["written"][0] for s in summaries) == [0, 1]  # one scene per shard, no overlap


def test_verification_changes_only_the_trial_outcomes():
    """Physics verification (on by default) adds trial_outcome on exactly the collision-free grasps and
    changes nothing else; with grasps.verify=false every grasp is 'not executed' (-1)."""
    from graspkit.data.format import NOT_EXECUTED, TRIAL_OUTCOMES

    kw = dict(layout="single", views=1, grasps={"n_samples": 60, "n_rotations": 4})
    on = gen.generate_scene(make_cfg("unused", **kw), 3)
    off = gen.generate_scene(make_cfg("unused", **{**kw, "grasps": {**kw["grasps"], "verify": False}}), 3)
    g_on, g_off = on.grasps, off.grasps
    for key in ("poses", "widths", "contacts", "object_index", "collision_free"):
        np.testing.assert_array_equal(getattr(g_on, key), getattr(g_off, key))
    np.testing.assert_array_equal(on.views[0].rgb, off.views[0].rgb)
    assert (g_off.trial_outcome == NOT_EXECUTED).all()
    np.testing.assert_array_equal(g_on.trial_outcome >= 0, g_on.collision_free)
    assert g_on.trial_outcome.max() < len(TRIAL_OUTCOMES)


def test_random_styles_change_only_the_pixels():
    """styles=random draws each scene's style from its own stream: objects, labels, cameras and
    geometry are those of styles=named with the same seed; the pixels and the manifest's style differ."""
    from pydantic import ValidationError

    kw = dict(layout="single", views=2, grasps={"n_samples": 60, "n_rotations": 4, "verify": False})
    named = gen.generate_scene(make_cfg("unused", **kw), 4)
    rand = gen.generate_scene(make_cfg("unused", styles="random", **kw), 4)
    again = gen.generate_scene(make_cfg("unused", styles="random", **kw), 4)
    for key in ("poses", "widths", "contacts", "object_index", "collision_free", "trial_outcome"):
        np.testing.assert_array_equal(getattr(named.grasps, key), getattr(rand.grasps, key))
    for a, b, c in zip(named.views, rand.views, again.views):
        np.testing.assert_array_equal(a.T_world_from_cam, b.T_world_from_cam)
        for key in ("depth", "instance", "sensor_depth"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        np.testing.assert_array_equal(a.keypoints.pixels, b.keypoints.pixels)
        assert np.abs(a.rgb.astype(int) - b.rgb.astype(int)).mean() > 5.0  # another look
        np.testing.assert_array_equal(b.rgb, c.rgb)  # deterministic
    assert named.style.name in ("studio_grey", "checker_lab", "wood_desk", "bright_white")
    assert rand.style.name == gen.random_style_name(0, 4) == "random/0/4" and rand.style.split == "seen"
    other = gen.generate_scene(make_cfg("unused", styles="random", **kw), 5)
    assert other.style.name == "random/0/5"
    with pytest.raises(ValidationError, match="styles=random"):
        make_cfg("unused", styles="random", style_split="unseen")


def _settle_scene(cfg, scene_id):
    """The objects of ``scene_id`` placed as ``generate_scene`` places them (same stream, no render)."""
    rng = np.random.default_rng([cfg.seed, scene_id])
    layout = cfg.layout if cfg.layout != "mixed" else ("clutter" if rng.random() < cfg.clutter_fraction else "single")
    models = gen.choose_objects(cfg, rng, layout)
    return models, gen.settle_scene_objects(cfg, models, rng)


def test_settle_max_time_lets_a_rocking_upright_bottle_settle():
    """Scene 124 of seed 23 is one upright bottle that still rocks after the upright settle's
    default 1 s in all 5 attempts (a SettleError, as measured generating 240 upright scenes);
    ``settle_max_time=3`` lets it come to rest standing (its axis 5.7 deg from vertical, on the rim
    of its base's convex parts), its mesh within the settle's 5 mm ``on_table_tol`` of the table
    (3.4 mm into it: the convex parts, not the mesh, touch the table)."""
    from graspkit.sim import SettleError

    cfg = gen.GenerateConfig(seed=23, placement="upright", progress=False)
    with pytest.raises(SettleError, match="not at rest after 1 s"):
        _settle_scene(cfg, 124)
    models, placed = _settle_scene(cfg.model_copy(update={"settle_max_time": 3.0}), 124)
    assert [m.family for m in models] == ["bottle"]
    T = placed[0].T_world_from_obj
    assert T[2, 2] > np.cos(np.deg2rad(10.0))  # still standing: its axis within 10 deg of vertical
    low = se3.transform_points(T, models[0].mesh.vertices)[:, 2].min()
    assert -0.005 <= low < 0.005
    with pytest.raises(ValueError, match="settle_max_time"):
        gen.GenerateConfig(settle_max_time=0.0)


def test_height_scale_stretches_only_the_objects():
    """``height_scale`` stretches every object vertically by a factor of U(lo, hi) from the scene's own
    stream: the families, materials, colours and footprints are those of the unstretched scene, the
    heights are the factors times the unstretched ones, every grasp label lies on the stretched
    meshes, and (1, 1) draws nothing (the scene of the default config, bit for bit)."""
    from pydantic import ValidationError

    kw = dict(layout="clutter", clutter_objects=(3, 3), min_challenging=1, placement="upright", seed=5)
    plain = gen.GenerateConfig(**kw)
    rng = np.random.default_rng([5, 2])
    base = gen.choose_objects(plain, rng, "clutter")
    assert gen.stretch_objects(plain, 2, base) == base  # off: the same objects, nothing drawn
    tall_cfg = gen.GenerateConfig(**kw, height_scale=(1.2, 1.6))
    tall = gen.stretch_objects(tall_cfg, 2, base)
    again = gen.stretch_objects(tall_cfg, 2, gen.choose_objects(plain, np.random.default_rng([5, 2]), "clutter"))
    factors = np.array([t.height / b.height for t, b in zip(tall, base)])
    assert ((factors >= 1.2) & (factors <= 1.6)).all() and len(set(np.round(factors, 9))) == len(base)
    np.testing.assert_allclose(factors, [t.params["height_scale"] for t in tall], rtol=1e-9)
    np.testing.assert_allclose([a.height for a in again], [t.height for t in tall], rtol=0, atol=0)
    for t, b in zip(tall, base):
        assert (t.family, t.material, t.color, t.name) == (b.family, b.material, b.color, b.name)
        np.testing.assert_allclose(t.extents[:2], b.extents[:2], atol=1e-12)
    scene = gen.generate_scene(
        make_cfg(
            "unused",
            layout="single",
            views=1,
            placement="upright",
            height_scale=(1.5, 1.5),
            grasps={"n_samples": 60, "n_rotations": 4, "verify": False},
        ),
        3,
    )
    flat = {"n_samples": 60, "n_rotations": 4, "verify": False}
    unstretched = gen.generate_scene(make_cfg("unused", layout="single", views=1, placement="upright", grasps=flat), 3)
    (obj,), (ref,) = scene.objects, unstretched.objects
    assert obj.model.family == ref.model.family
    assert obj.model.height == pytest.approx(1.5 * ref.model.height, rel=1e-9)
    world = se3.transform_points(obj.T_world_from_obj, obj.model.mesh.vertices)
    c = scene.grasps.contacts.reshape(-1, 3)
    # every contact lies on the stretched mesh (the labeller saw it), up to the labeller's own tolerance
    mesh_world = trimesh.Trimesh(world, obj.model.mesh.faces, process=False)
    _, dist, _ = trimesh.proximity.closest_point(mesh_world, c)
    assert len(c) > 0 and dist.max() < 2e-3
    assert c[:, 2].max() > ref.model.height  # contacts above the unstretched object's top exist
    with pytest.raises(ValidationError, match="height_scale"):
        gen.GenerateConfig(height_scale=(1.5, 1.2))
    with pytest.raises(ValidationError):
        gen.GenerateConfig(height_scale=(0.0, 1.2))


def test_procedural_fraction_draws_training_only_shapes():
    """``procedural_fraction = q`` draws each object from the procedural families with probability
    q: 0 is exactly the draw without them, 1 only them (distinct families while there are
    enough); the drawn share follows q; a generated scene of such an object is labelled on its
    mesh like any other, and its manifest records the object's own split."""
    from pydantic import ValidationError

    from graspkit.data.objects import families_in_split

    procedural = set(families_in_split("procedural"))
    kw = dict(layout="clutter", clutter_objects=(3, 3), min_challenging=1, seed=5)
    plain, zero = gen.GenerateConfig(**kw), gen.GenerateConfig(**kw, procedural_fraction=0.0)
    a = gen.choose_objects(plain, np.random.default_rng(9), "clutter")
    b = gen.choose_objects(zero, np.random.default_rng(9), "clutter")
    assert [(o.family, o.material, o.params) for o in a] == [(o.family, o.material, o.params) for o in b]
    assert not {o.family for o in a} & procedural
    only = gen.GenerateConfig(**kw, procedural_fraction=1.0)
    for s in range(5):
        objs = gen.choose_objects(only, np.random.default_rng(s), "clutter")
        assert {o.family for o in objs} <= procedural and len({o.family for o in objs}) == 3
        assert {o.split for o in objs} == {"procedural"}
    half = gen.GenerateConfig(layout="single", procedural_fraction=0.3)
    drawn = [gen.choose_objects(half, np.random.default_rng(s), "single")[0].family for s in range(400)]
    share = np.mean([f in procedural for f in drawn])
    assert abs(share - 0.3) < 4 * np.sqrt(0.3 * 0.7 / 400)  # binomial, 4 sigma
    with pytest.raises(ValidationError, match="procedural_fraction"):
        gen.GenerateConfig(procedural_fraction=1.5)
    flat = {"n_samples": 60, "n_rotations": 4, "verify": False}
    cfg = make_cfg("unused", layout="single", views=1, placement="upright", procedural_fraction=1.0, grasps=flat)
    scene = gen.generate_scene(cfg, 3)
    (obj,) = scene.objects
    assert obj.model.family in procedural and obj.model.split == "procedural"
    world = se3.transform_points(obj.T_world_from_obj, obj.model.mesh.vertices)
    c = scene.grasps.contacts.reshape(-1, 3)
    _, dist, _ = trimesh.proximity.closest_point(trimesh.Trimesh(world, obj.model.mesh.faces, process=False), c)
    assert len(c) > 0 and dist.max() < 2e-3


def test_procedural_objects_round_trip_through_the_format(tmp_path):
    """A written dataset records each procedural object's own split (``"procedural"``) in its
    manifest, and the reader validates and returns it; the scene's split stays the config's."""
    flat = {"n_samples": 60, "n_rotations": 4, "verify": False}
    cfg = make_cfg(
        tmp_path, n_scenes=1, layout="single", views=1, placement="upright", procedural_fraction=1.0, grasps=flat
    )
    assert gen.generate_dataset(cfg)["written"] == [0]
    (path,) = list_scenes(tmp_path)
    scene = load_scene(path)
    assert scene.manifest.object_split == "familiar"
    assert [o.model.split for o in scene.objects] == ["procedural"]
    assert json.loads((path / "manifest.json").read_text())["objects"][0]["split"] == "procedural"

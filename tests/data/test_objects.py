"""Tests of the parametric household-object library (graspkit.data.objects)."""

from __future__ import annotations

import json
import math
from functools import cache

import numpy as np
import pytest
import trimesh

from graspkit.core.errors import GraspkitError
from graspkit.data.objects import (
    FAMILIES,
    MATERIAL_CLASSES,
    SPLITS,
    MeshFileNotFoundError,
    MeshLoadError,
    ObjectModel,
    ObjectSpecError,
    UnknownObjectError,
    families_in_split,
    load_object,
    make_object,
    object_library,
    physical_properties,
)

SEEDS = (0, 1, 2)
FAMILY_NAMES = sorted(FAMILIES)


@cache
def built(family: str, seed: int) -> ObjectModel:
    return make_object(family, np.random.default_rng(seed))


def section_radii(mesh: trimesh.Trimesh, z: float, axis_xy: tuple[float, float]) -> np.ndarray:
    """Distances from the vertical axis through axis_xy of the cross-section points at height z."""
    segments = trimesh.intersections.mesh_plane(mesh, [0.0, 0.0, 1.0], [0.0, 0.0, z])
    pts = segments.reshape(-1, 3)
    return np.hypot(pts[:, 0] - axis_xy[0], pts[:, 1] - axis_xy[1])


def floor_height(mesh: trimesh.Trimesh, axis_xy: tuple[float, float], z_from: float) -> float:
    """Height of the first surface met by a ray cast straight down the axis from z_from."""
    locations, _, _ = mesh.ray.intersects_location([[axis_xy[0], axis_xy[1], z_from]], [[0.0, 0.0, -1.0]])
    return float(locations[:, 2].max())


# --------------------------------------------------------------------------- the family table


def test_family_table_and_splits() -> None:
    required = {"cocktail_glass", "narrow_glass", "tumbler", "mug", "bottle", "can", "bowl", "kettle", "box", "spoon"}
    required |= {"tube", "wine_glass", "jar"}
    procedural = {"proc_lathe", "proc_prism", "proc_compound"}
    assert set(FAMILIES) == required | procedural
    familiar, unfamiliar = families_in_split("familiar"), families_in_split("unfamiliar")
    assert set(familiar).isdisjoint(unfamiliar)
    assert set(familiar) | set(unfamiliar) == required == set(families_in_split("all"))
    assert set(unfamiliar) == {"narrow_glass", "kettle", "tube", "jar"}
    # the training-only families are never part of the benchmark's "all" (the protocols' objects)
    assert set(families_in_split("procedural")) == procedural
    assert all(FAMILIES[f].split == "procedural" for f in procedural)
    for split in SPLITS:  # both splits can show every photometric class
        declared = {m for f in families_in_split(split) for m, p in FAMILIES[f].materials.items() if p > 0}
        assert declared == set(MATERIAL_CLASSES)


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_spec_is_consistent(family: str) -> None:
    spec = FAMILIES[family]
    assert spec.name == family and spec.split in SPLITS
    assert set(spec.materials) <= set(MATERIAL_CLASSES)
    assert math.isclose(sum(spec.materials.values()), 1.0)
    assert 0.005 <= spec.height_range[0] < spec.height_range[1] <= 0.26
    assert 0.03 <= spec.width_range[0] < spec.width_range[1] <= 0.26
    with pytest.raises(TypeError):
        spec.materials["normal"] = 1.0  # read-only mapping


def test_expected_materials() -> None:
    """The brief's material rules: glasses transparent; cans, kettles, spoons often metal; mugs/boxes normal."""
    for f in ("cocktail_glass", "wine_glass", "narrow_glass"):
        assert dict(FAMILIES[f].materials) == {"transparent": 1.0}
    for f in ("can", "kettle", "spoon"):
        assert FAMILIES[f].materials["reflective"] >= 0.5
    for f in ("mug", "box"):
        assert dict(FAMILIES[f].materials) == {"normal": 1.0}
    assert FAMILIES["tube"].materials["normal"] >= 0.5
    assert set(FAMILIES["bottle"].materials) == {"transparent", "normal"}


# --------------------------------------------------------------------------- every family builds a sane mesh


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_family_builds_closed_volume_in_object_frame(family: str, seed: int) -> None:
    obj = built(family, seed)
    mesh, spec = obj.mesh, FAMILIES[family]
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume
    assert mesh.volume > 0 and obj.volume == pytest.approx(mesh.volume)
    assert mesh.body_count == 1
    # outward winding: the topmost vertex's faces point up on average, the bottom ones down
    assert mesh.vertex_normals[np.argmax(mesh.vertices[:, 2]), 2] > 0
    assert mesh.vertex_normals[np.argmin(mesh.vertices[:, 2]), 2] < 0
    # object frame: resting on z = 0, bbox centred on the z axis
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-12)
    assert 0.5 * (lo[0] + hi[0]) == pytest.approx(0.0, abs=1e-12)
    assert 0.5 * (lo[1] + hi[1]) == pytest.approx(0.0, abs=1e-12)
    # size: inside the family's envelope and physically household-sized (metres)
    assert obj.height == pytest.approx(obj.extents[2]) == pytest.approx(hi[2])
    assert obj.width == pytest.approx(max(obj.extents[:2]))
    assert spec.height_range[0] <= obj.height <= spec.height_range[1]
    assert spec.width_range[0] <= obj.width <= spec.width_range[1]
    assert obj.extents.min() >= 0.005 and obj.extents.max() <= 0.26
    # labels
    assert obj.name == f"{family}_0000" and obj.family == family and obj.split == spec.split
    assert obj.material in MATERIAL_CLASSES and spec.materials.get(obj.material, 0.0) > 0
    assert len(obj.color) == 3 and all(0.0 <= c <= 1.0 for c in obj.color)
    assert json.loads(json.dumps(obj.params)) == obj.params


# --------------------------------------------------------------------------- hollow vessels: mm-level checks

# family -> (cavity floor height from params, height of a wall cross-section, horizontal wall / normal wall range)
VESSELS = {
    "tumbler": (lambda p: p["base"], lambda p: 0.5 * p["height"], (1.0, 1.02)),
    "mug": (lambda p: p["base"], lambda p: 0.5 * p["height"], (1.0, 1.0)),
    "bowl": (lambda p: p["foot_height"] + p["wall"], lambda p: p["height"] - 0.002, (1.0, 1.25)),
    "cocktail_glass": (
        lambda p: p["foot_thickness"] + p["stem_height"] + p["bowl_base"],
        lambda p: p["foot_thickness"] + p["stem_height"] + 0.7 * p["bowl_height"],
        (1.0, 2.0),
    ),
    "wine_glass": (
        lambda p: p["foot_thickness"] + p["stem_height"] + p["bowl_base"],
        lambda p: p["foot_thickness"] + p["stem_height"] + 0.75 * p["bowl_height"],
        (1.0, 1.5),
    ),
    "narrow_glass": (
        lambda p: p["foot_thickness"] + p["stem_height"] + p["bowl_base"],
        lambda p: p["foot_thickness"] + p["stem_height"] + 0.75 * p["bowl_height"],
        (1.0, 1.5),
    ),
}


def vessel_axis(obj: ObjectModel) -> tuple[float, float]:
    if obj.family == "mug":  # the handle is on +x, so the cup axis sits one radius in from -x
        return (float(obj.mesh.bounds[0, 0] + obj.params["radius"]), 0.0)
    return (0.0, 0.0)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("family", sorted(VESSELS))
def test_vessel_is_open_with_realistic_walls(family: str, seed: int) -> None:
    obj = built(family, seed)
    mesh, p = obj.mesh, obj.params
    floor_of, wall_z_of, (ratio_lo, ratio_hi) = VESSELS[family]
    ax, ay = vessel_axis(obj)
    floor = floor_of(p)
    # the cavity floor is exactly where the parameters put it (a flat disc), with material below
    assert floor_height(mesh, (ax, ay), obj.height + 0.01) == pytest.approx(floor, abs=1e-7)
    assert mesh.contains([[ax, ay, 0.5 * floor]])[0]
    # the cavity is empty and open at the top: nothing above a point just over the floor
    above_floor = np.array([[ax, ay, floor + 0.002]])
    assert not mesh.contains(above_floor)[0]
    assert not mesh.ray.intersects_any(above_floor, [[0.0, 0.0, 1.0]])[0]
    # wall thickness (horizontal, at a height through the wall), against the sampled normal thickness
    wall = p["wall"]
    r = section_radii(mesh, wall_z_of(p), (ax, ay))
    if family == "mug":
        r = r[r < p["radius"] + 1e-4]  # drop the handle's section
    mid = 0.5 * (r.min() + r.max())
    horizontal = r.max() - r[r < mid].max()  # ring vertices lie on the true circles
    assert ratio_lo * wall - 1e-6 <= horizontal <= ratio_hi * wall + 1e-6
    assert 0.001 <= wall <= 0.005  # glass 1.2-2.5 mm, ceramics 3-5 mm


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("family", ["bottle", "can", "jar", "kettle"])
def test_closed_containers_are_solid(family: str, seed: int) -> None:
    obj = built(family, seed)
    v = obj.mesh.vertices
    base = v[v[:, 2] < 1e-12]  # the revolved base disc, centred on the body axis
    axis_xy = 0.5 * (base[:, :2].min(axis=0) + base[:, :2].max(axis=0))
    if family != "kettle":  # the kettle's spout and handle move its bbox centre off the body axis
        np.testing.assert_allclose(axis_xy, 0.0, atol=1e-12)
    z = 0.5 * obj.params.get("body_height", obj.params.get("height"))
    assert obj.mesh.contains([[axis_xy[0], axis_xy[1], z]])[0]


@pytest.mark.parametrize("seed", SEEDS)
def test_spoon_is_thin_with_a_shallow_hollow_bowl(seed: int) -> None:
    obj = built("spoon", seed)
    p = obj.params
    # the arched handle lifts the neck 20-30 mm: above the 8.8 mm a Panda's fingertips reach below the contacts
    assert 0.02 <= obj.height <= 0.03 and obj.extents[1] <= 0.04 and obj.extents[0] >= 0.14
    bowl_centre_x = float(obj.mesh.bounds[1, 0] - p["bowl_half_length"])
    # the bowl's floor, seen from above, is one wall thickness above the table
    assert floor_height(obj.mesh, (bowl_centre_x, 0.0), 0.05) == pytest.approx(p["bowl_wall"], abs=1e-7)
    assert not obj.mesh.contains([[bowl_centre_x, 0.0, p["bowl_wall"] + 0.001]])[0]


@pytest.mark.parametrize("seed", SEEDS)
def test_tube_flattens_to_a_crimp(seed: int) -> None:
    obj = built("tube", seed)
    p, v = obj.params, obj.mesh.vertices
    assert obj.height == pytest.approx(2 * p["radius"], abs=1e-7)  # round end rests on the table (float32 booleans)
    crimp = v[v[:, 0] > v[:, 0].max() - 1e-7]
    assert np.ptp(crimp[:, 2]) == pytest.approx(p["crimp_thickness"], abs=1e-7)
    assert np.ptp(crimp[:, 1]) == pytest.approx(math.pi * p["radius"] * p["crimp_spread"], rel=1e-6)


@pytest.mark.parametrize("seed", range(40))
def test_a_box_fits_the_gripper_on_every_face(seed: int) -> None:
    # two sides within 65 mm: whichever face it rests on, one horizontal side fits the 80 mm opening
    # (less the labels' 10 mm margin) and the vertical side is above the fingertips' 8.8 mm reach
    sides = np.sort(built("box", seed).mesh.extents)
    assert sides[1] <= 0.065 + 1e-9 and sides[0] >= 0.030 - 1e-9
    for face in range(3):  # resting on the face normal to side `face`
        horizontal = np.delete(sides, face)
        assert horizontal.min() <= 0.065 + 1e-9 and sides[face] > 0.0088


# --------------------------------------------------------------------------- determinism and materials


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_deterministic_per_seed_and_seeds_differ(family: str) -> None:
    a = make_object(family, np.random.default_rng(123))
    b = make_object(family, np.random.default_rng(123))
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
    assert (a.params, a.material, a.color) == (b.params, b.material, b.color)
    c = built(family, 0)
    assert c.params != a.params
    assert c.mesh.vertices.shape != a.mesh.vertices.shape or not np.allclose(c.mesh.vertices, a.mesh.vertices)


def test_object_library_is_deterministic_and_split_independent() -> None:
    everything = object_library("all", seed=3, per_family=2)
    names = [o.name for o in everything]
    benchmark = families_in_split("all")
    assert len(names) == 2 * len(benchmark) == len(set(names))
    assert names == [f"{family}_{i:04d}" for family in benchmark for i in range(2)]
    again = object_library("all", seed=3, per_family=2)
    familiar = object_library("familiar", seed=3, per_family=2)
    unfamiliar = object_library("unfamiliar", seed=3, per_family=2)
    assert {o.name for o in familiar + unfamiliar} == set(names)
    by_name = {o.name: o for o in familiar + unfamiliar}
    for o, o2 in zip(everything, again):
        np.testing.assert_array_equal(o.mesh.vertices, o2.mesh.vertices)
        np.testing.assert_array_equal(o.mesh.vertices, by_name[o.name].mesh.vertices)
        assert o.split == FAMILIES[o.family].split
    assert {o.split for o in familiar} == {"familiar"} and {o.split for o in unfamiliar} == {"unfamiliar"}
    procedural = object_library("procedural", seed=3, per_family=2)
    assert {o.split for o in procedural} == {"procedural"} and not {o.name for o in procedural} & set(names)
    other = object_library("familiar", seed=4, per_family=1)
    assert all(x.params != y.params for x, y in zip(other, familiar[::2]))


def test_material_override_keeps_geometry() -> None:
    base = make_object("tumbler", np.random.default_rng(9))
    for material in MATERIAL_CLASSES:
        forced = make_object("tumbler", np.random.default_rng(9), material=material)
        assert forced.material == material
        np.testing.assert_array_equal(forced.mesh.vertices, base.mesh.vertices)
    assert make_object("mug", np.random.default_rng(0), material={"reflective": 1.0}).material == "reflective"
    lib = object_library("unfamiliar", seed=0, per_family=1, material="transparent")
    assert {o.material for o in lib} == {"transparent"}


def test_materials_follow_declared_probabilities() -> None:
    rng = np.random.default_rng(0)
    n = 300
    counts = {m: 0 for m in MATERIAL_CLASSES}
    for _ in range(n):
        counts[make_object("tumbler", rng).material] += 1
    assert counts["reflective"] == 0
    # transparent with p = 0.8: 240 expected, sd ~ 6.9; a 4-sd band
    assert 212 <= counts["transparent"] <= 268 and counts["transparent"] + counts["normal"] == n


def test_colors_by_material() -> None:
    glass = make_object("wine_glass", np.random.default_rng(0))
    assert min(glass.color) >= 0.9  # near-white transmission tint
    metal = make_object("can", np.random.default_rng(0), material="reflective")
    assert max(metal.color) - min(metal.color) <= 0.5 and min(metal.color) >= 0.4


# --------------------------------------------------------------------------- bad inputs


def test_unknown_family_lists_valid_ones() -> None:
    with pytest.raises(UnknownObjectError) as info:
        make_object("teapot", np.random.default_rng(0))
    assert isinstance(info.value, KeyError) and isinstance(info.value, GraspkitError)
    message = str(info.value)
    assert "teapot" in message and all(f in message for f in FAMILIES)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"material": "metal"},
        {"material": {"normal": 0.5}},
        {"material": {"normal": 1.5, "reflective": -0.5}},
        {"material": {"chrome": 1.0}},
        {"index": -1},
        {"index": 1.5},
    ],
)
def test_make_object_bad_arguments(kwargs: dict) -> None:
    with pytest.raises(ObjectSpecError):
        make_object("mug", np.random.default_rng(0), **kwargs)


def test_make_object_needs_a_generator() -> None:
    with pytest.raises(ObjectSpecError, match="Generator"):
        make_object("mug", 0)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs", [{"split": "train"}, {"seed": -1}, {"seed": 1.5}, {"per_family": 0}, {"per_family": True}]
)
def test_object_library_bad_arguments(kwargs: dict) -> None:
    with pytest.raises(ObjectSpecError):
        object_library(**kwargs)


def test_object_model_enforces_frame_and_labels() -> None:
    good = built("can", 0)
    moved = good.mesh.copy()
    moved.apply_translation([0.0, 0.0, 0.01])
    fields = {"name": "x", "family": "can", "material": "normal", "split": "familiar", "params": {}}
    with pytest.raises(ObjectSpecError, match="object-frame"):
        ObjectModel(mesh=moved, color=(0.5, 0.5, 0.5), **fields)
    with pytest.raises(ObjectSpecError, match="color"):
        ObjectModel(mesh=good.mesh, color=(0.5, 1.5, 0.5), **fields)
    with pytest.raises(ObjectSpecError, match="material"):
        ObjectModel(mesh=good.mesh, color=(0.5, 0.5, 0.5), **{**fields, "material": "metal"})
    with pytest.raises(ObjectSpecError, match="split"):
        ObjectModel(mesh=good.mesh, color=(0.5, 0.5, 0.5), **{**fields, "split": "test"})


# --------------------------------------------------------------------------- user meshes


@pytest.mark.parametrize("ext", ["stl", "obj", "ply", "glb"])
def test_load_object_round_trip_with_scale(tmp_path, ext: str) -> None:
    source = built("mug", 0)
    in_mm = source.mesh.copy()
    in_mm.apply_translation([0.1, -0.2, 0.3])  # an arbitrary placement in the file
    in_mm.apply_scale(1000.0)  # a file in millimetres
    path = tmp_path / f"my_mug.{ext}"
    in_mm.export(path)
    obj = load_object(path, scale=0.001, material="reflective", split="unfamiliar")
    assert obj.name == "user_my_mug" and obj.family == "user" and obj.material == "reflective"
    assert obj.split == "unfamiliar" and obj.params == {"source": str(path), "scale": 0.001, "repairs": []}
    np.testing.assert_allclose(obj.mesh.bounds, source.mesh.bounds, atol=1e-7)
    assert obj.volume == pytest.approx(source.volume, rel=1e-5)
    half = load_object(path, scale=0.0005, name="small", family="mug")
    assert half.name == "small" and half.family == "mug"
    np.testing.assert_allclose(half.extents, 0.5 * source.extents, atol=1e-7)
    assert half.volume == pytest.approx(source.volume / 8.0, rel=1e-5)
    assert half.mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-12)


def test_load_object_inverts_inward_winding(tmp_path) -> None:
    box = trimesh.creation.box(extents=(0.05, 0.04, 0.03))
    box.invert()
    path = tmp_path / "inside_out.stl"
    box.export(path)
    obj = load_object(path)
    assert obj.params["repairs"] == ["invert"] and obj.volume == pytest.approx(0.05 * 0.04 * 0.03, rel=1e-6)
    np.testing.assert_allclose(obj.mesh.bounds, [[-0.025, -0.02, 0.0], [0.025, 0.02, 0.03]], atol=1e-7)


def test_load_object_open_mesh_raises_or_is_repaired(tmp_path) -> None:
    box = trimesh.creation.box(extents=(0.05, 0.04, 0.03))
    open_box = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)  # one triangle missing
    path = tmp_path / "open_box.obj"
    open_box.export(path)
    with pytest.raises(MeshLoadError, match="not watertight"):
        load_object(path)
    fixed = load_object(path, repair=True)
    assert "fill_holes" in fixed.params["repairs"] and fixed.mesh.is_volume
    assert fixed.volume == pytest.approx(0.05 * 0.04 * 0.03, rel=1e-6)
    # a hole bigger than trimesh can fill is still an error
    tube = trimesh.creation.annulus(r_min=0.01, r_max=0.012, height=0.05, sections=24)
    sleeve = trimesh.Trimesh(tube.vertices, tube.faces[np.abs(tube.face_normals[:, 2]) < 0.5])  # no end rings
    path = tmp_path / "sleeve.stl"
    sleeve.export(path)
    with pytest.raises(MeshLoadError, match="after repair"):
        load_object(path, repair=True)


def test_load_object_bad_inputs(tmp_path) -> None:
    with pytest.raises(MeshFileNotFoundError) as info:
        load_object(tmp_path / "missing.stl")
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, GraspkitError)
    garbage = tmp_path / "garbage.obj"
    garbage.write_text("this is not a mesh\n")
    with pytest.raises(MeshLoadError, match="no triangle mesh"):
        load_object(garbage)
    cloud = tmp_path / "cloud.ply"
    cloud.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n0 0 0\n1 0 0\n0 1 0\n"
    )
    with pytest.raises(MeshLoadError, match="no triangle mesh"):
        load_object(cloud)
    unknown = tmp_path / "mesh.xyz123"
    unknown.write_text("1 2 3\n")
    with pytest.raises(MeshLoadError):
        load_object(unknown)
    good = tmp_path / "box.stl"
    trimesh.creation.box(extents=(0.05, 0.04, 0.03)).export(good)
    for scale in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ObjectSpecError, match="scale"):
            load_object(good, scale=scale)
    with pytest.raises(ObjectSpecError, match="material"):
        load_object(good, material="chrome")  # type: ignore[arg-type]
    with pytest.raises(ObjectSpecError, match="split"):
        load_object(good, split="held_out")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- physical properties


def test_densities_are_the_handbook_values():
    from graspkit.data.objects import PHYSICAL_MATERIALS

    assert {k: m.density for k, m in PHYSICAL_MATERIALS.items() if k in ("glass", "steel", "ceramic", "aluminium")} == {
        "glass": 2500.0,
        "steel": 7900.0,
        "ceramic": 2400.0,
        "aluminium": 2700.0,
    }
    assert all(m.source for m in PHYSICAL_MATERIALS.values())


def test_mass_models_by_hand():
    """Solid: density x volume; closed shell: density x wall x area; open vessel: half the area."""
    box = built("box", 0)  # a filled carton, solid
    assert physical_properties(box).mass == pytest.approx(250.0 * box.mesh.volume, rel=1e-12)
    can = make_object("can", np.random.default_rng(0), material="reflective")  # empty aluminium shell
    assert physical_properties(can).mass == pytest.approx(2700.0 * 0.00012 * can.mesh.area, rel=1e-12)
    mug = make_object("mug", np.random.default_rng(0), material="reflective")  # steel sheet, walls both sides
    assert physical_properties(mug).mass == pytest.approx(7900.0 * 0.0008 * mug.mesh.area / 2, rel=1e-12)
    glass = make_object("wine_glass", np.random.default_rng(0))  # modelled glass walls: solid
    p = physical_properties(glass)
    assert (p.material, p.wall) == ("glass", None) and p.mass == pytest.approx(2500.0 * glass.volume, rel=1e-12)


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_every_family_is_light_enough_for_a_panda(family):
    """2 pads x 40 N x mu 0.8 hold 64 N: every instance in every class its family takes weighs
    under 0.8 kg (a tenth of that), and glasses, mugs and bowls weigh what real ones do."""
    for material in FAMILIES[family].materials:
        masses = [physical_properties(make_object(family, np.random.default_rng([7, i]), material=material)).mass
                  for i in range(5)]  # fmt: skip
        assert min(masses) > 0.002 and max(masses) < 0.8, (material, masses)
    if family in ("wine_glass", "mug", "bowl"):
        assert 0.1 < physical_properties(built(family, 0)).mass < 0.6


def test_user_meshes_keep_the_simulator_default(tmp_path):
    path = tmp_path / "b.stl"
    trimesh.creation.box((0.1, 0.1, 0.1)).export(path)
    p = physical_properties(load_object(path))
    assert p.material == "user" and p.mass == pytest.approx(0.5, rel=1e-5)  # float32 STL vertices


@pytest.mark.slow
@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_every_family_has_a_grasp_that_holds_in_physics(family):
    """A family whose every instance is ungraspable is a bug: an upright instance (seed 0) has a
    collision-free antipodal grasp that holds through lift and shake in MuJoCo (labeller +
    :func:`graspkit.sim.verify_grasps` on 30 collision-free grasps spread over the label set)."""
    from graspkit.core.gripper import ParallelJawGripper
    from graspkit.data.generate import GenerateConfig, GraspLabelConfig, scene_grasps, settle_scene_objects, table_mesh
    from graspkit.sim import convex_parts, verify_grasps

    cfg = GenerateConfig(placement="upright", progress=False)
    obj = built(family, 0)
    [placed] = settle_scene_objects(cfg, [obj], np.random.default_rng(0))
    grasps, _, free = scene_grasps([placed], ParallelJawGripper.panda(), GraspLabelConfig(), table_mesh((1.2, 0.8)),
                                   np.random.default_rng(0))  # fmt: skip
    free_idx = np.flatnonzero(free)
    idx = free_idx[np.unique(np.linspace(0, free_idx.size - 1, min(30, free_idx.size)).astype(int))]
    assert idx.size, f"{family}: no collision-free grasp"
    codes = verify_grasps(obj.mesh, placed.T_world_from_obj, np.asarray(grasps.poses)[idx],
                          np.asarray(grasps.widths)[idx], parts=convex_parts(obj.mesh),
                          mass=physical_properties(obj).mass, table_size=(1.2, 0.8))  # fmt: skip
    assert (codes == 0).any(), f"{family}: none of {idx.size} grasps held ({np.bincount(codes, minlength=7)})"


def test_stretch_height_hand_worked_box():
    """A 4 x 3 x 10 cm box stretched by 1.5 is 4 x 3 x 15 cm, 1.5x the volume, in the same frame;
    the factor multiplies into ``params``; the original is untouched; bad factors are refused."""
    from graspkit.data.objects import ObjectModel, ObjectSpecError, stretch_height

    mesh = trimesh.creation.box(extents=(0.04, 0.03, 0.10))
    mesh.apply_translation([0.0, 0.0, 0.05])
    box = ObjectModel("box_0000", "box", "normal", "familiar", mesh, {"height": 0.10}, (0.5, 0.5, 0.5))
    tall = stretch_height(box, 1.5)
    np.testing.assert_allclose(tall.extents, [0.04, 0.03, 0.15], atol=1e-12)
    assert tall.volume == pytest.approx(1.5 * 0.04 * 0.03 * 0.10, rel=1e-12)
    assert tall.mesh.bounds[0, 2] == 0.0 and tall.params == {"height": 0.10, "height_scale": 1.5}
    assert stretch_height(tall, 2.0).params["height_scale"] == 3.0
    assert box.height == pytest.approx(0.10) and "height_scale" not in box.params
    assert tall.mesh.is_watertight and tall.mesh.is_winding_consistent and tall.volume > 0
    for bad in (0.0, -1.0, float("nan"), float("inf"), True, "2"):
        with pytest.raises(ObjectSpecError, match="stretch_height"):
            stretch_height(box, bad)

"""The table-plane depth (closed form vs. the plane equation) and the dense field head."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.components.dense import DenseFieldHead, plane_depth_at_keypoints
from graspkit.components.layers import halve_resolution
from graspkit.components.plane import plane_depth, plane_depth_map
from graspkit.core.errors import FieldError
from graspkit.core.representation import FieldSpec


def _look_at(eye, target=(0.0, 0.0, 0.0)):
    """``T_base_from_cam`` of an OpenCV camera at ``eye`` looking at ``target`` (base +z up)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


K1 = torch.tensor([[[100.0, 0.0, 50.0], [0.0, 100.0, 40.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)


def test_straight_down_camera_hand_worked():
    # a camera 0.8 m above the plane z = 0.1 looking straight down: every pixel's z-depth is 0.7
    T = torch.from_numpy(_look_at((0.0, 0.0, 0.8), (0.0, 0.0, 0.0)))[None]
    uv = torch.tensor([[[50.0, 40.0], [0.0, 0.0], [99.0, 79.0]]], dtype=torch.float64)
    depth, valid = plane_depth(K1, T, uv, height=0.1)
    assert valid.all()
    assert torch.allclose(depth, torch.full_like(depth, 0.7), atol=1e-12)


def test_tilted_camera_hand_worked():
    # camera at (0, -1, 1) looking at the origin (45 deg down): the centre ray meets z = 0 at the
    # origin, at distance sqrt(2), which is its z-depth (the principal ray)
    T = torch.from_numpy(_look_at((0.0, -1.0, 1.0)))[None]
    depth, valid = plane_depth(K1, T, torch.tensor([[[50.0, 40.0]]], dtype=torch.float64))
    assert bool(valid.all()) and math.isclose(float(depth), math.sqrt(2.0), rel_tol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.3, 1.5), st.floats(20.0, 80.0), st.floats(0.0, 360.0), st.floats(-0.05, 0.05),
    st.floats(0.0, 99.0), st.floats(0.0, 79.0),
)  # fmt: skip
def test_points_at_the_plane_depth_lie_on_the_plane(radius, elevation, azimuth, height, u, v):
    el, az = math.radians(elevation), math.radians(azimuth)
    eye = radius * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    T = _look_at(eye)
    depth, valid = plane_depth(K1, torch.from_numpy(T)[None], torch.tensor([[[u, v]]], dtype=torch.float64),
                               height=height)  # fmt: skip
    ray = np.linalg.solve(K1[0].numpy(), [u, v, 1.0])
    if bool(valid[0, 0]):
        p = T[:3, :3] @ (float(depth[0, 0]) * ray) + T[:3, 3]
        assert abs(p[2] - height) < 1e-9
        assert float(depth[0, 0]) > 0
    else:  # the ray does not go down towards the plane, only grazes it, or meets it beyond 5 m
        down = -(T[:3, :3] @ ray)[2]
        assert down / np.linalg.norm(ray) <= 1e-3 + 1e-12 or (T[2, 3] - height) / down > 5.0 - 1e-9
        assert float(depth[0, 0]) == 5.0


def test_rays_above_the_horizon_are_invalid():
    T = torch.from_numpy(_look_at((0.0, 0.0, 0.5), (1.0, 0.0, 0.6)))[None]  # looking slightly up
    depth, valid = plane_depth(K1, T, torch.tensor([[[50.0, 0.0]]], dtype=torch.float64), max_depth=4.0)
    assert not bool(valid[0, 0]) and float(depth[0, 0]) == 4.0


def test_plane_depth_map_follows_the_cell_convention():
    T = torch.from_numpy(_look_at((0.2, -0.5, 0.6)))[None]
    dmap, vmap = plane_depth_map(K1, T, (80, 100), stride=4)
    assert dmap.shape == (1, 1, 20, 25) and bool(vmap.all())
    i, j = 7, 11
    d, _ = plane_depth(K1, T, torch.tensor([[[4.0 * j, 4.0 * i]]], dtype=torch.float64))
    assert float(dmap[0, 0, i, j]) == pytest.approx(float(d), abs=1e-12)


def test_halve_centres_sample_k_on_pixel_2k():
    ramp = torch.arange(20, dtype=torch.float64).expand(1, 1, 10, 20).clone()
    half = halve_resolution(ramp)
    assert half.shape == (1, 1, 5, 10)
    assert torch.allclose(half[0, 0, 2, 1:], 2.0 * torch.arange(1, 10, dtype=torch.float64))  # interior exact


FIELDS = (
    FieldSpec("d", (), "m", "camera", "depth", role="depth"),
    FieldSpec("w", (), "m", "none", "width", role="width"),
    FieldSpec("phi", (), "rad", "base", "angle", role="angle"),
    FieldSpec("n_x", (3,), "1", "camera", "closing axis", role="closing_direction"),
)


def _head(**kw):
    torch.manual_seed(0)
    return DenseFieldHead(FIELDS, max_width=0.08, backbone="test_resnet", neck_channels=8, head_channels=8, **kw)


def _plane(B, H, W):
    T = torch.from_numpy(_look_at((0.0, -0.4, 0.4))).float().expand(B, 4, 4)
    K = K1.float().expand(B, 3, 3)
    d, _ = plane_depth_map(K, T, (H, W))
    return K, T, d


@pytest.mark.parametrize("downsample", [1, 2])
def test_dense_head_shapes_and_ranges(downsample):
    head = _head(downsample=downsample).eval()
    K, T, plane = _plane(2, 64, 96)
    out = head(torch.rand(2, 3, 64, 96), plane)
    s = 4 * downsample
    assert head.stride == s
    assert out["d"].shape == (2, 64 // s, 96 // s) and out["n_x"].shape == (2, 3, 64 // s, 96 // s)
    kp = torch.tensor([[10.0, 5.5], [95.0, 63.0], [0.0, 0.0]])
    bidx = torch.tensor([0, 1, 1])
    at = plane_depth_at_keypoints({"K": K, "T_base_from_cam": T}, kp, bidx)
    f = head.at_pixels(out, kp, bidx, at)
    assert f["d"].shape == (3,) and f["n_x"].shape == (3, 3)
    assert bool((f["d"] > 0).all() and (f["d"] <= at + 1e-6).all())  # never behind the table
    assert bool(((f["w"] > 0) & (f["w"] < 0.08)).all() and ((f["phi"] > 0) & (f["phi"] < math.pi)).all())
    assert torch.allclose(torch.linalg.vector_norm(f["n_x"], dim=-1), torch.ones(3), atol=1e-5)
    # the initial depth is 0.9 of the table's (the bias)
    assert torch.allclose(torch.exp(out["d"]).mean(), torch.tensor(0.9), atol=0.05)


def test_dense_head_depth_at_a_keypoint_is_the_ratio_map_times_the_exact_plane_depth():
    head = _head().eval()
    K, T, plane = _plane(1, 64, 96)
    out = head(torch.rand(1, 3, 64, 96), plane)
    kp = torch.tensor([[8.0, 12.0]])  # exactly on cell (3, 2)
    at = plane_depth_at_keypoints({"K": K, "T_base_from_cam": T}, kp, torch.tensor([0]))
    d = head.at_pixels(out, kp, torch.tensor([0]), at)["d"]
    assert float(d) == pytest.approx(float(at * torch.exp(out["d"][0, 3, 2])), rel=1e-6)
    assert float(at) == pytest.approx(float(plane[0, 0, 12, 8]), rel=1e-6)


def test_dense_head_loss_has_gradients_and_overfits():
    head = _head().train()
    K, T, plane = _plane(2, 64, 96)
    g = torch.Generator().manual_seed(1)
    image = torch.rand(2, 3, 64, 96, generator=g)
    depth = plane * 0.8
    instance = torch.zeros(2, 64, 96, dtype=torch.long)
    instance[:, 20:40, 30:60] = 1
    kp = torch.tensor([[40.0, 28.0], [50.0, 30.0], [33.0, 22.0], [57.0, 37.0]])
    bidx = torch.tensor([0, 0, 1, 1])
    n = torch.nn.functional.normalize(torch.randn(4, 3, generator=g), dim=-1)
    batch = {"K": K, "T_base_from_cam": T, "depth": depth, "instance": instance}
    at = plane_depth_at_keypoints(batch, kp, bidx)
    targets = {"d": at * 0.8, "w": torch.tensor([0.02, 0.03, 0.04, 0.05]),
               "phi": torch.tensor([0.5, 1.0, 1.5, 2.0]), "n_x": n}  # fmt: skip
    opt = torch.optim.Adam(head.parameters(), lr=3e-3)
    first = None
    for _ in range(40):
        terms = head.loss_terms(head(image, plane), batch, plane, kp, bidx, targets, at)
        loss = head.loss_from_terms(terms)
        if first is None:
            first = {k: float(v) for k, v in terms.items()}
            loss.backward()
            grads = [p.grad for p in head.parameters() if p.grad is not None]
            assert grads and all(torch.isfinite(g).all() for g in grads)
            opt.zero_grad()
            continue
        opt.zero_grad()
        loss.backward()
        opt.step()
    last = {k: float(v) for k, v in head.loss_terms(head(image, plane), batch, plane, kp, bidx, targets, at).items()}
    assert set(first) == {"dense_depth", "d", "w", "phi", "n_x"}
    assert sum(last.values()) < sum(first.values()) / 4


def test_dense_head_rejects_bad_options():
    with pytest.raises(FieldError, match="downsample"):
        _head(downsample=3)
    with pytest.raises(FieldError, match="tolerances"):
        _head(tolerances={"depth": 0.0})
    with pytest.raises(FieldError, match="loss_weights"):
        _head(loss_weights={"nope": 1.0})


def test_dense_depth_term_matches_a_per_image_reference():
    # two images with different depths: the term must pair each image's prediction with its own truth
    head = _head().eval()
    _, _, plane = _plane(2, 64, 96)
    depth = torch.stack([plane[0] * 0.9, plane[1] * 0.7])
    instance = torch.zeros(2, 64, 96, dtype=torch.long)
    instance[0, :, :48] = 1
    pred = torch.log(torch.tensor([0.8, 0.7])).reshape(2, 1, 1).expand(2, 16, 24).clone()
    out = {"d": pred, "w": torch.zeros(2, 16, 24), "phi": torch.zeros(2, 16, 24), "n_x": torch.zeros(2, 3, 16, 24)}
    batch = {"depth": depth, "instance": instance}
    empty = torch.zeros((0, 2))
    targets = {f.name: torch.zeros((0, *f.shape)) for f in FIELDS}
    terms = head.loss_terms(out, batch, plane, empty, torch.zeros(0, dtype=torch.long), targets, torch.zeros(0))
    num = den = 0.0
    for b in range(2):  # slow reference, cell by cell
        for i in range(16):
            for j in range(24):
                w = 1.0 if instance[b, 4 * i, 4 * j] > 0 else 0.1
                t = math.log(float(depth[b, 0, 4 * i, 4 * j] / plane[b, 0, 4 * i, 4 * j]))
                num += w * abs(float(pred[b, i, j]) - t) / 0.02
                den += w
    assert float(terms["dense_depth"]) == pytest.approx(num / den, rel=1e-4)
    assert {k: float(v) for k, v in terms.items() if k != "dense_depth"} == {"d": 0.0, "w": 0.0, "phi": 0.0, "n_x": 0.0}


def test_near_terms_match_a_cell_by_cell_reference():
    # every object cell within near_radius px of a keypoint of its own image takes that nearest
    # keypoint's w / phi / n_x; a slow loop over cells and keypoints is the reference
    head = _head(near_radius=9.0).eval()
    _, _, plane = _plane(2, 64, 96)
    g = torch.Generator().manual_seed(3)
    out = {"d": torch.zeros(2, 16, 24), "w": torch.rand(2, 16, 24, generator=g) * 0.08,
           "phi": torch.rand(2, 16, 24, generator=g) * math.pi,
           "n_x": torch.nn.functional.normalize(torch.randn(2, 3, 16, 24, generator=g), dim=1)}  # fmt: skip
    instance = torch.zeros(2, 64, 96, dtype=torch.long)
    instance[0, 8:40, 16:60] = 1
    instance[1, 20:64, 40:96] = 2
    kp = torch.tensor([[30.0, 20.0], [44.0, 22.0], [60.0, 40.0], [70.0, 41.0]])
    bidx = torch.tensor([0, 0, 1, 1])
    targets = {"d": torch.ones(4), "w": torch.tensor([0.01, 0.02, 0.03, 0.04]),
               "phi": torch.tensor([0.3, 0.6, 0.9, 1.2]),
               "n_x": torch.nn.functional.normalize(torch.randn(4, 3, generator=g), dim=-1)}  # fmt: skip
    terms = head.near_terms(out, {"instance": instance}, kp, bidx, targets)
    sums = {"w": 0.0, "phi": 0.0, "n_x": 0.0}
    n = 0
    for b in range(2):
        for i in range(16):
            for j in range(24):
                if instance[b, 4 * i, 4 * j] <= 0:
                    continue
                best = None
                for k in range(4):
                    if int(bidx[k]) != b:
                        continue
                    dist = math.hypot(4 * j - float(kp[k, 0]), 4 * i - float(kp[k, 1]))
                    if dist <= 9.0 and (best is None or dist < best[0]):
                        best = (dist, k)
                if best is None:
                    continue
                k = best[1]
                n += 1
                sums["w"] += abs(float(out["w"][b, i, j] - targets["w"][k])) / 0.01
                sums["phi"] += abs(float(out["phi"][b, i, j] - targets["phi"][k])) / 0.1
                sums["n_x"] += float(torch.linalg.vector_norm(out["n_x"][b, :, i, j] - targets["n_x"][k])) / 0.1
    assert n > 10
    assert set(terms) == {"near_w", "near_phi", "near_n_x"}
    for name, total in sums.items():
        assert float(terms[f"near_{name}"]) == pytest.approx(total / n, rel=1e-5)
    # the near terms are weighted near_weight x the field's weight in the total
    head.near_weight = 0.5
    assert float(head.loss_from_terms({"near_w": torch.tensor(2.0), "w": torch.tensor(1.0)})) == pytest.approx(2.0)
    # off by default: no near terms, and no cell within the radius gives zeros
    assert "near_w" not in _head().loss_terms(out, {}, plane, kp, bidx, targets, torch.ones(4))
    far = head.near_terms(out, {"instance": instance}, kp + 500.0, bidx, targets)
    assert {k: float(v) for k, v in far.items()} == {"near_w": 0.0, "near_phi": 0.0, "near_n_x": 0.0}


def test_contact_depth_map_is_read_at_keypoints_and_the_dense_map_elsewhere():
    """With contact_depth the head has a second depth map: keypoints read it (and its keypoint term
    trains it), the dense term and a dense-only reading use the dense map; off by default."""
    from graspkit.components.dense import CONTACT_SUFFIX

    plain = _head()
    assert not any(k.startswith("contact.") for k in plain.state_dict())
    head = _head(contact_depth=True).eval()
    K, T, plane = _plane(1, 64, 96)
    out = head(torch.rand(1, 3, 64, 96), plane)
    assert set(out) == {"d", "w", "phi", "n_x", "d" + CONTACT_SUFFIX}
    assert out["d_contact"].shape == out["d"].shape == (1, 16, 24)
    assert float(out["d_contact"].max()) <= 0.0  # the same ratio parameterisation: never behind the table
    kp = torch.tensor([[8.0, 12.0]])  # exactly on cell (3, 2)
    at = plane_depth_at_keypoints({"K": K, "T_base_from_cam": T}, kp, torch.tensor([0]))
    d = head.at_pixels(out, kp, torch.tensor([0]), at)["d"]
    assert float(d) == pytest.approx(float(at * torch.exp(out["d_contact"][0, 3, 2])), rel=1e-6)
    dense = head.at_pixels({"d": out["d"]}, kp, torch.tensor([0]), at, fields=("d",))["d"]
    assert float(dense) == pytest.approx(float(at * torch.exp(out["d"][0, 3, 2])), rel=1e-6)
    # gradients: the keypoint term reaches only the contact branch's output, the dense term only the dense one
    head.train()
    out = head(torch.rand(1, 3, 64, 96), plane)
    out = {k: v.detach().requires_grad_(True) for k, v in out.items()}
    batch = {"depth": plane * 0.8}
    targets = {"d": at * 0.7, "w": torch.tensor([0.03]), "phi": torch.tensor([1.0]), "n_x": torch.tensor([[1.0, 0, 0]])}
    terms = head.loss_terms(out, batch, plane, kp, torch.tensor([0]), targets, at)
    terms["d"].backward(retain_graph=True)
    assert out["d"].grad is None and float(out["d_contact"].grad.abs().sum()) > 0
    out["d_contact"].grad = None
    terms["dense_depth"].backward()
    assert out["d_contact"].grad is None and float(out["d"].grad.abs().sum()) > 0
    with pytest.raises(FieldError, match="contact_depth"):
        _head(contact_depth=1)


# ----------------------------------------------------------------------------- inflate_inputs (train.init)
@pytest.fixture(scope="module")
def no_normals_head():
    """A saved head of RGB inputs (trained with ``normal_source=none``), weights perturbed away from
    their initialisation so that every input column matters."""
    head = _head()
    with torch.no_grad():
        for p in head.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return head.double().eval()


def test_a_contact_map_the_saved_head_lacks_starts_as_its_dense_map(no_normals_head):
    """train.init of a contact_depth head from a plain one: the contact branch is a copy of the dense
    depth branch (the same maps), every other weight as saved; a saved contact branch is kept."""
    torch.manual_seed(3)
    head = DenseFieldHead(FIELDS, max_width=0.08, backbone="test_resnet", neck_channels=8, head_channels=8,
                          contact_depth=True).double()  # fmt: skip
    saved = no_normals_head.state_dict()
    state = head.adapt_state_dict(saved, {"name": "dense"}, {"normal_source": {"name": "none"}})
    assert set(state) == set(head.state_dict())
    head.load_state_dict(state)
    head.eval()
    _, _, plane = _plane(2, 64, 96)
    x = torch.rand(2, 3, 64, 96, dtype=torch.float64)
    out, ref = head(x, plane.double()), no_normals_head(x, plane.double())
    assert torch.equal(out["d_contact"], out["d"]) and torch.equal(out["d"], ref["d"])
    assert torch.equal(out["w"], ref["w"])
    # the copy is not shared storage: training the contact branch leaves the dense one alone
    with torch.no_grad():
        head.contact["d"][-1].bias.add_(1.0)
    assert not torch.equal(head(x, plane.double())["d_contact"], out["d"])
    assert torch.equal(head(x, plane.double())["d"], out["d"])
    # a saved contact branch is not overwritten
    mine = head.state_dict()
    again = head.seed_contact_branches(mine)
    assert all(torch.equal(again[k], mine[k]) for k in mine)
    # without contact_depth nothing is added
    assert set(no_normals_head.seed_contact_branches(saved)) == set(saved)


def _inflated(saved, **kw):
    torch.manual_seed(1)  # another initialisation than the saved head's
    head = DenseFieldHead(FIELDS, max_width=0.08, backbone="test_resnet", neck_channels=8, head_channels=8,
                          in_chans=6, **kw).double()  # fmt: skip
    saved_pipeline = {"normal_source": {"name": "none"}}
    head.load_state_dict(head.adapt_state_dict(saved.state_dict(), {"name": "dense"}, saved_pipeline))
    return head.eval()


def test_inflated_inputs_sit_between_rgb_and_plane(no_normals_head):
    head = _inflated(no_normals_head)
    assert head.input_channels(6) == ["rgb"] * 3 + ["normals"] * 3 + ["plane"]
    [key] = head.input_conv_keys()
    old, new = no_normals_head.state_dict()[key], head.state_dict()[key]
    assert old.shape[1] == 4 and new.shape[1] == 7
    assert torch.equal(new[:, :3], old[:, :3]) and torch.equal(new[:, 6], old[:, 3])  # RGB, plane
    assert not new[:, 3:6].any()  # the normal channels start at zero weight
    saved = no_normals_head.state_dict()
    assert all(torch.equal(v, saved[k]) for k, v in head.state_dict().items() if k != key)


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.1, 10.0))
def test_an_inflated_head_computes_the_saved_heads_maps_whatever_the_normals(no_normals_head, seed, scale):
    g = torch.Generator().manual_seed(seed)
    rgb = torch.rand(2, 3, 32, 48, generator=g, dtype=torch.float64)
    normals = scale * torch.randn(2, 3, 32, 48, generator=g, dtype=torch.float64)
    _, _, plane = _plane(2, 32, 48)
    plane = plane.double()
    head = _inflated(no_normals_head)
    with torch.no_grad():
        want = no_normals_head(rgb, plane)
        got = head(torch.cat([rgb, normals], dim=1), plane)
    assert want.keys() == got.keys()
    for k in want:
        torch.testing.assert_close(got[k], want[k], rtol=0.0, atol=1e-12)


def test_the_normal_input_weights_get_gradients(no_normals_head):
    head = _inflated(no_normals_head).train()
    [key] = head.input_conv_keys()
    _, _, plane = _plane(2, 32, 48)
    maps = torch.cat([torch.rand(2, 3, 32, 48), F.normalize(torch.randn(2, 3, 32, 48), dim=1)], dim=1).double()
    out = head(maps, plane.double())
    sum(v.sum() for v in out.values()).backward()
    grad = dict(head.named_parameters())[key].grad
    assert grad is not None and bool((grad[:, 3:6].abs().sum(dim=(1, 2, 3)) > 0).all())


def test_inflation_is_refused_the_other_way_and_for_other_fields(no_normals_head):
    from graspkit.core.errors import ConfigError

    with_normals = _inflated(no_normals_head)
    plain = _head().double()
    with pytest.raises(ConfigError, match=r"reads 6 image channels.*does not initialise one without"):
        plain.adapt_state_dict(with_normals.state_dict(), {"name": "dense"})
    # a head that does not regress n_x (a normal source with closing_direction=true provides it)
    no_n_x = DenseFieldHead(FIELDS[:3], max_width=0.08, backbone="test_resnet", neck_channels=8, head_channels=8,
                            in_chans=6)  # fmt: skip
    with pytest.raises(ConfigError, match=r"regresses \['d', 'n_x', 'phi', 'w'\], this one \['d', 'phi', 'w'\]"):
        no_n_x.adapt_state_dict(no_normals_head.state_dict(), {"name": "dense"})
    with pytest.raises(ConfigError, match="inflate_inputs"):
        plain.inflate_inputs(no_normals_head.state_dict())
    # the same shapes: nothing to adapt, the state is returned as it is
    state = no_normals_head.state_dict()
    same = plain.adapt_state_dict(state, {"name": "dense"})
    assert same.keys() == state.keys() and all(same[k] is state[k] for k in state)


# ----------------------------------------------------------------------------- angle_bins
def test_angle_bins_decode_hand_worked():
    head = _head(angle_bins=4)  # bins of pi/4: centres pi/8, 3pi/8, 5pi/8, 7pi/8
    big = 50.0
    one_hot = torch.tensor([[0.0, big, 0.0, 0.0]])
    torch.testing.assert_close(head.angle_from_logits(one_hot), torch.tensor([3 * math.pi / 8]))
    # two adjacent equal bins (the rest negligible): their midpoint; a far third bin is ignored
    pair = torch.tensor([[0.0, big, big, -big], [big, -big, -big, big - 1.0]])
    torch.testing.assert_close(head.angle_from_logits(pair)[0], torch.tensor(math.pi / 2))
    p = torch.softmax(pair[1], -1)
    mean01 = (p[0] * math.pi / 8 + p[1] * 3 * math.pi / 8) / (p[0] + p[1])
    assert float(head.angle_from_logits(pair)[1]) == pytest.approx(float(mean01))
    # uniform logits: bin 0 wins the argmax tie, its neighbour counts too
    torch.testing.assert_close(head.angle_from_logits(torch.zeros(1, 4)), torch.tensor([math.pi / 4]))
    idx = head.angle_bin_index(torch.tensor([0.0, math.pi / 4 - 1e-6, math.pi / 4, math.pi - 1e-9, math.pi]))
    assert idx.tolist() == [0, 0, 1, 3, 3]
    for bad in (1, -2, 2.5, True):
        with pytest.raises(FieldError, match="angle_bins"):
            _head(angle_bins=bad)


def test_angle_bins_classify_the_mode_and_train_by_cross_entropy():
    """A binned angle reads its logits map at the keypoints, its loss is the cross-entropy of the
    target bin and flows into the bin branch only (the unused regression branch gets none); a
    regressing head's state loads into a binned one with the bins fresh (a branch option)."""
    head = _head(angle_bins=6)
    B, H, W = 1, 32, 48
    _, _, plane = _plane(B, H, W)
    out = head(torch.rand(B, 3, H, W), plane)
    assert out["phi_bins"].shape == (B, 6, *out["phi"].shape[-2:])
    torch.testing.assert_close(out["phi"], head.angle_from_logits(out["phi_bins"], dim=1))
    kp = torch.tensor([[10.0, 12.0], [30.0, 20.0]])
    bi = torch.zeros(2, dtype=torch.long)
    at = head.at_pixels(out, kp, bi, torch.ones(2))
    from graspkit.components.crops import sample_at_pixels

    logits = sample_at_pixels(out["phi_bins"], kp / head.stride, bi)
    torch.testing.assert_close(at["phi"], head.angle_from_logits(logits))
    targets = {"d": torch.ones(2), "w": torch.full((2,), 0.03), "phi": torch.tensor([0.1, 2.9]),
               "n_x": torch.tensor([[1.0, 0, 0], [0, 1.0, 0]])}  # fmt: skip
    terms = head.loss_terms(out, {}, plane, kp, bi, targets, torch.ones(2))
    want = torch.nn.functional.cross_entropy(logits, torch.tensor([0, 5]))
    torch.testing.assert_close(terms["phi"], want)
    terms["phi"].backward()
    assert head.angle_bin_branches["phi"][-1].weight.grad.abs().sum() > 0
    assert head.branches["phi"][-1].weight.grad is None
    regressing = _head()
    state = {k: v for k, v in regressing.state_dict().items()}
    missing = set(head.state_dict()) - set(state)
    assert missing and all(k.startswith(head.branch_prefixes) for k in missing)


# ----------------------------------------------------------------------------- mirror_angles
@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0.0, math.pi), min_size=2, max_size=2), st.booleans())
def test_mirror_angles_cost_an_angle_and_its_mirror_the_same(phis, near):
    """With ``mirror_angles`` the angle term (and its ``near_`` term) is the same for targets ``x``
    and ``pi - x``, and equals the hand-worked ``| |p - pi/2| - |x - pi/2| | / tolerance``; without
    it the mirrored targets cost differently."""
    from graspkit.components.dense import mirror_fold

    B, H, W = 1, 32, 48
    _, _, plane = _plane(B, H, W)
    kp = torch.tensor([[10.0, 12.0], [30.0, 20.0]])
    bi = torch.zeros(2, dtype=torch.long)
    inst = torch.ones(B, H, W, dtype=torch.long)
    phi = torch.tensor(phis, dtype=torch.float32)
    base = {"d": torch.ones(2), "w": torch.full((2,), 0.03), "n_x": torch.tensor([[1.0, 0, 0], [0, 1.0, 0]])}
    kw = {"near_radius": 6.0} if near else {}
    head = _head(mirror_angles=True, **kw).eval()
    image = torch.rand(B, 3, H, W, generator=torch.Generator().manual_seed(1))
    out = head(image, plane)
    a = head.loss_terms(out, {"instance": inst}, plane, kp, bi, {**base, "phi": phi}, torch.ones(2))
    b = head.loss_terms(out, {"instance": inst}, plane, kp, bi, {**base, "phi": math.pi - phi}, torch.ones(2))
    torch.testing.assert_close(a["phi"], b["phi"])
    if near:
        torch.testing.assert_close(a["near_phi"], b["near_phi"])
    p = head.at_pixels(out, kp, bi, torch.ones(2))["phi"]
    want = ((p - math.pi / 2).abs() - (phi - math.pi / 2).abs()).abs().mean() / head.tolerances["angle"]
    torch.testing.assert_close(a["phi"], want)
    torch.testing.assert_close(mirror_fold(phi), mirror_fold(math.pi - phi))
    plain = _head(**kw).eval()
    out = plain(image, plane)
    a = plain.loss_terms(out, {"instance": inst}, plane, kp, bi, {**base, "phi": phi}, torch.ones(2))
    b = plain.loss_terms(out, {"instance": inst}, plane, kp, bi, {**base, "phi": math.pi - phi}, torch.ones(2))
    p = plain.at_pixels(out, kp, bi, torch.ones(2))["phi"]
    torch.testing.assert_close(a["phi"], (p - phi).abs().mean() / plain.tolerances["angle"])


def test_mirror_angles_bad_values():
    for bad in (1, "yes", None):
        with pytest.raises(FieldError, match="mirror_angles"):
            _head(mirror_angles=bad)
    with pytest.raises(FieldError, match="mirror_angles"):
        _head(mirror_angles=True, angle_bins=6)
    assert "mirror_angles" in DenseFieldHead.loss_options

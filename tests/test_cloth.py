"""The cloth world (section IV-A): garments, physics, picker, determinism, bad input."""
import numpy as np
import pytest

from t2f_lite import make_garment, particle_positions, pick_place
from t2f_lite.bench.sim import check_state
from t2f_lite.sim.cloth import copy_cloth, keypoint_xy, limit_strain, settle
from t2f_lite.sim.garments import GARMENT_KINDS, SIZE_BOUNDS, keypoint_names
from t2f_lite.sim.metrics import fold_target, mpd


@pytest.mark.parametrize("kind", GARMENT_KINDS)
def test_garment_grid_spacing_and_keypoints(kind):
    c = make_garment(kind, 3)
    structural = c.rest_len[c.link_kind == 0]
    assert 0.017 < structural.min() and structural.max() < 0.023  # about 2 cm
    assert set(c.keypoints) == set(keypoint_names(kind))
    assert c.n_particles >= 300
    # links join near particles only (no link across the trousers' leg gap)
    assert c.rest_len.max() < 0.05


def test_towel_size_bounds():
    sides = [np.ptp(make_garment("towel", s).rest[:, 0]) for s in range(20)]
    lo, hi = SIZE_BOUNDS["towel"]["side"]
    assert lo - 1e-9 <= min(sides) and max(sides) <= hi + 1e-9
    assert max(sides) - min(sides) > 0.02  # the size really varies with the seed


def test_keypoints_follow_the_garment_frame():
    """'left sleeve' is the garment's left, whatever the rotation."""
    for angle in (-40, 0, 40):
        c = make_garment("tshirt", 0, angle_deg=angle)
        theta = np.deg2rad(angle)
        right_axis = np.array([np.cos(theta), np.sin(theta)])
        left, right = keypoint_xy(c, "left_sleeve"), keypoint_xy(c, "right_sleeve")
        assert (right - left) @ right_axis > 0.4
        up = np.array([-np.sin(theta), np.cos(theta)])
        assert (keypoint_xy(c, "collar") - keypoint_xy(c, "bottom_middle")) @ up > 0.3


def test_same_seed_bit_identical():
    a, b = make_garment("trousers", 11), make_garment("trousers", 11)
    assert np.array_equal(a.pos, b.pos)
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    for _ in range(6):
        for c, rng in ((a, rng_a), (b, rng_b)):
            i = int(rng.integers(c.n_particles))
            pick_place(c, c.pos[i], rng.uniform(-0.4, 0.4, 2))
    assert np.array_equal(particle_positions(a), particle_positions(b))
    assert np.array_equal(a.layer, b.layer)
    assert not np.array_equal(make_garment("trousers", 12).pos, a.pos)


def test_fold_is_the_analytic_reflection_and_lies_on_top():
    c = make_garment("towel", 4)
    flat = c.pos.copy()
    p, q = keypoint_xy(c, "top_left"), keypoint_xy(c, "bottom_right")
    out = pick_place(c, p, q)
    assert out["mode"] == "fold" and out["grasped"]
    assert mpd(c.pos, fold_target(flat, p, q)) < 1e-9
    flap = np.any(np.abs(c.pos - flat) > 1e-9, axis=1)
    assert flap.sum() > 0.4 * c.n_particles
    assert np.all(c.layer[flap] == 1) and np.all(c.layer[~flap] == 0)


def test_second_fold_stacks_layers():
    c = make_garment("towel", 2)
    pick_place(c, keypoint_xy(c, "top_left"), keypoint_xy(c, "bottom_left"))
    pick_place(c, keypoint_xy(c, "bottom_right"), keypoint_xy(c, "bottom_left"))
    assert sorted(np.unique(c.layer)) == [0, 1, 2, 3]


def test_miss_is_a_reported_no_op():
    c = make_garment("towel", 0)
    before = c.pos.copy()
    out = pick_place(c, (0.44, 0.44), (0.0, 0.0))
    assert out["mode"] == "miss" and not out["grasped"] and out["grasp_dist_m"] > 0.03
    assert np.array_equal(before, c.pos)


def test_drag_moves_the_cloth_without_stretching_it():
    c = make_garment("towel", 0, angle_deg=0)
    centre = keypoint_xy(c, "centre")
    out = pick_place(c, centre, centre + np.array([0.25, 0.0]))
    assert out["mode"] == "drag"
    # released at the place point; the links it stretched pull it back a little as the cloth settles
    assert np.linalg.norm(keypoint_xy(c, "centre") - (centre + [0.25, 0.0])) < 0.01
    assert c.pos[:, 0].mean() > centre[0] + 0.1  # the rest followed
    assert check_state(c, None) == []


def test_tension_only_links_buckle_in_compression():
    """Pushing a corner towards the centre does not push the rest: links go slack."""
    c = make_garment("towel", 0, angle_deg=0)
    far = keypoint_xy(c, "bottom_right").copy()
    corner = c.keypoints["top_left"]
    c.pos[corner] = c.pos[corner] + np.array([0.05, -0.05])  # squeeze the corner inward
    settle(c)
    assert np.allclose(keypoint_xy(c, "bottom_right"), far, atol=1e-6)
    length = np.linalg.norm(c.pos[c.links[:, 0]] - c.pos[c.links[:, 1]], axis=1)
    assert np.any(length < 0.8 * c.rest_len)  # slack links exist, nothing pushed them back


def test_strain_limiting_restores_rest_lengths():
    c = make_garment("towel", 0)
    c.pos[0] += 0.2
    limit_strain(c, pinned=0, max_strain=1.05, iterations=500)
    assert check_state(c, None) == []


def test_hinge_frames_swing_from_flat_to_reflected():
    c = make_garment("towel", 1)
    p, q = keypoint_xy(c, "top_left"), keypoint_xy(c, "bottom_right")
    before = copy_cloth(c)
    out = pick_place(c, p, q, return_frames=True)
    frames = out["frames"]
    assert np.allclose(frames[0][:, :2], before.pos, atol=1e-9)
    assert np.allclose(frames[-1][:, :2], c.pos, atol=1e-9)
    assert max(f[:, 2].max() for f in frames) > 0.1  # the flap was lifted


def test_path_end_is_the_place_point():
    c = make_garment("towel", 1)
    p, q = keypoint_xy(c, "top_left"), keypoint_xy(c, "bottom_right")
    path = np.array([[p[0], p[1], 0.0], [p[0], p[1], 0.15], [q[0], q[1], 0.15], [q[0], q[1], 0.0]])
    pick_place(c, p, path=path)
    assert np.allclose(keypoint_xy(c, "top_left"), q, atol=1e-9)


@pytest.mark.parametrize("bad", [(np.nan, 0.0), (0.0, 0.7), (1, 2, 3), "x"])
def test_bad_points_are_clear_value_errors(bad):
    c = make_garment("towel", 0)
    with pytest.raises(ValueError, match="pick point|place point|shape|could not convert|must be"):
        pick_place(c, bad, (0.0, 0.0))
    with pytest.raises(ValueError):
        pick_place(c, (0.0, 0.0), bad)


@pytest.mark.parametrize("steps", [10**9, -5, 2.5, True, "10"])
def test_bad_settle_steps_are_clear_value_errors(steps):
    c = make_garment("towel", 0)
    before = c.pos.copy()
    with pytest.raises(ValueError, match=r"settle_steps must be an integer in \[0, 10000\]"):
        pick_place(c, keypoint_xy(c, "top_left"), (0.0, 0.0), settle_steps=steps)
    assert np.array_equal(c.pos, before)  # checked before the cloth is touched
    with pytest.raises(ValueError, match=r"steps must be an integer in \[0, 10000\]"):
        settle(c, steps)
    settle(c, 0)
    settle(c, np.int64(2))


def test_unknown_garment_and_part():
    with pytest.raises(ValueError, match="unknown garment 'jacket'.*towel, tshirt, trousers"):
        make_garment("jacket")
    with pytest.raises(ValueError, match="unknown part 'hood'.*known parts"):
        keypoint_xy(make_garment("tshirt"), "hood")
    with pytest.raises(ValueError, match="seed"):
        make_garment("towel", seed=-1)
    with pytest.raises(ValueError, match="side must lie"):
        make_garment("towel", size={"side": 2.0})


def test_fuzz_invariants_small():
    from t2f_lite.bench.sim import fuzz

    res = fuzz(150, seed=3)
    assert res["fuzz_actions"] >= 147
    assert res["fuzz_failures"] == 0, res["fuzz_examples"]


def test_a_part_under_a_fold_is_covered():
    """cloth.is_covered: a corner folded over the centre covers it; the corner on top is in sight."""
    from t2f_lite.sim.cloth import is_covered

    towel = make_garment("towel", 0)
    centre = towel.keypoints["centre"]
    assert not is_covered(towel, centre)
    pick_place(towel, keypoint_xy(towel, "top_left"), keypoint_xy(towel, "centre"))
    assert is_covered(towel, centre) and not is_covered(towel, towel.keypoints["top_left"])

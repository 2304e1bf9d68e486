"""The anchors' spatial augmentation (training/augment.py): the labels move with the image, the
depth is resampled without invented values, p = 0 changes nothing and draws nothing, and the
training batch carries the moved labels."""
from __future__ import annotations

import numpy as np
import pytest

from t2f_lite.data.dataset import make_shard
from t2f_lite.training.augment import MAX_DEG, MAX_PX, affine, augment_batch, move_pixels
from t2f_lite.training.demos import demos_from_records


@pytest.fixture(scope="module")
def demos():
    return demos_from_records(make_shard("train", 0, 0, 6, size=64))


def test_a_marked_pixel_lands_on_its_moved_label():
    """An image that is black but for a bright 3x3 square centred on the pick pixel: after the
    augmentation the square's centroid is the moved pick label (within half a pixel)."""
    rng = np.random.default_rng(0)
    for _ in range(10):
        rgb = np.zeros((1, 64, 64, 3), np.uint8)
        u, v = rng.integers(16, 48, 2)
        pick = np.array([[u, v]], np.float32)
        rgb[0, v - 1:v + 2, u - 1:u + 2] = 255
        depth = np.ones((1, 64, 64), np.float32)
        out_rgb, _, out_pick, _, _ = augment_batch(rgb, depth, pick, pick.copy(), None, 1.0, rng)
        w = out_rgb[0, :, :, 0].astype(np.float64)
        vv, uu = np.mgrid[:64, :64]
        centroid = np.array([(w * uu).sum(), (w * vv).sum()]) / w.sum()
        assert np.hypot(*(centroid - out_pick[0])) <= 0.5
        assert np.abs(out_pick - pick).max() <= MAX_PX + 32 * np.sin(np.radians(MAX_DEG)) * np.sqrt(2) + 1e-3


def test_moves_every_label_and_keeps_depth_values(demos):
    rng = np.random.default_rng(1)
    rgb, depth, pick, place, kp = (demos[k] for k in ("rgb", "depth", "pick", "place", "keypoints"))
    out = augment_batch(rgb, depth, pick, place, kp, 1.0, rng)
    o_rgb, o_depth, o_pick, o_place, o_kp = out
    assert o_rgb.shape == rgb.shape and o_rgb.dtype == np.uint8 and o_depth.dtype == np.float32
    assert not np.array_equal(o_rgb, rgb) and not np.array_equal(o_pick, pick)
    # nearest-neighbour depth: every value is one the image had (no depth between cloth and table)
    for i in range(len(depth)):
        assert np.isin(o_depth[i], depth[i]).all()
    # one map per image moves its pick, place and keypoints alike: recover it from pick and place
    for i in range(len(rgb)):
        finite = np.isfinite(kp[i, :, 0])
        if np.array_equal(o_pick[i], pick[i]):
            continue                                    # left unaugmented (a label would leave)
        angle = np.degrees(np.arctan2(*(o_place[i] - o_pick[i])[::-1]) - np.arctan2(*(place[i] - pick[i])[::-1]))
        assert abs((angle + 180) % 360 - 180) <= MAX_DEG + 1e-3
        assert np.isnan(o_kp[i, ~finite]).all()
    assert np.array_equal(rgb, demos["rgb"]) and np.array_equal(pick, demos["pick"])   # inputs untouched


def test_off_is_a_no_op_and_bad_probabilities_are_refused(demos):
    rng = np.random.default_rng(2)
    state = rng.bit_generator.state
    out = augment_batch(demos["rgb"], demos["depth"], demos["pick"], demos["place"], None, 0.0, rng)
    assert out[0] is demos["rgb"] and out[2] is demos["pick"] and rng.bit_generator.state == state
    for p in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="augmentation probability"):
            augment_batch(demos["rgb"], demos["depth"], demos["pick"], demos["place"], None, p, rng)


def test_affine_is_a_rotation_about_the_centre_plus_the_shift():
    m = affine(90.0, np.array([2.0, -3.0]), 65)            # centre (32, 32)
    assert np.allclose(move_pixels(m, np.array([32.0, 32.0])), [34.0, 29.0])
    p = move_pixels(m, np.array([[42.0, 32.0]]))[0] - [2.0, -3.0]
    assert np.allclose(np.hypot(*(p - 32.0)), 10.0, atol=1e-4)


def test_training_batch_carries_the_moved_labels(demos):
    """make_batch with the config's "augment": the Gaussian targets peak at the moved labels."""
    import torch

    from t2f_lite.perception.model import build_model
    from t2f_lite.training.train import make_batch

    tiny = {"encoder": dict(image_size=64, patch=16, dim=16, vision_layers=1, text_layers=1, heads=2,
                            mlp_ratio=2.0, embed_dim=8, max_len=32), "d_h": 4, "channels": 4, "augment": 1.0}
    model = build_model(tiny)
    x, ids, gp, gq, labels = make_batch(model, demos, np.arange(4), np.random.default_rng(3))
    assert labels["keypoints"].shape == demos["keypoints"][:4].shape
    assert not np.array_equal(labels["pick"], demos["pick"][:4])
    for i in range(4):
        v, u = np.unravel_index(int(torch.argmax(gp[i])), gp[i].shape)
        assert np.hypot(u - labels["pick"][i, 0], v - labels["pick"][i, 1]) <= 1.0

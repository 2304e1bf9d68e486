"""Segmentation (section III-C stand-in for Grounding DINO + SAM): measured IoU against the renderer's
ground-truth mask on every garment and every folded state of the five tasks."""
from __future__ import annotations

import numpy as np
import pytest

from t2f_lite.data.tasks import TASKS, run_oracle
from t2f_lite.sim.camera import CAMERA_HEIGHT_M, world_to_pixel
from t2f_lite.sim.metrics import mask_iou
from t2f_lite.sim.rendering import TABLE_RGB, cloth_mask, render
from t2f_lite.perception import segment as S


def _states():
    """Every state (flat and after each fold) of every task, seeds 0-2: (name, Cloth)."""
    out = []
    for name in TASKS:
        for seed in range(3):
            for k, st in enumerate(run_oracle(name, seed=seed)):
                out.append((f"{name}-s{seed}-step{k}", st))
    return out


STATES = _states()


def test_iou_on_all_garments_and_folded_states():
    ious = {}
    for name, st in STATES:
        rgb, depth = render(st)
        ious[name] = mask_iou(S.segment(rgb, depth)["mask"], cloth_mask(st))
    worst = min(ious, key=ious.get)
    assert ious[worst] >= 0.95, f"worst IoU {ious[worst]:.4f} on {worst}"
    assert {st.kind for _, st in STATES} == {"towel", "tshirt", "trousers"}


def test_iou_with_sensor_noise():
    rng = np.random.default_rng(0)
    worst = 1.0
    for name, st in STATES[::4]:
        rgb, _ = render(st)
        noisy = np.clip(rgb + rng.normal(0, 6, rgb.shape), 0, 255).astype(np.uint8)
        worst = min(worst, mask_iou(S.cloth_mask(noisy), cloth_mask(st)))
    assert worst >= 0.95, worst


def test_box_is_the_mask_box_and_masked_observation_is_bare_table_outside():
    st = STATES[5][1]
    rgb, depth = render(st)
    out = S.segment(rgb, depth)
    vs, us = np.nonzero(out["mask"])
    assert out["box"] == (us.min(), vs.min(), us.max() + 1, vs.max() + 1)
    keep = out["mask"] & out["workspace"]
    assert np.all(out["rgb"][~keep] == np.array(TABLE_RGB, np.uint8))
    assert np.all(out["depth"][~keep] == np.float32(CAMERA_HEIGHT_M))
    assert np.array_equal(out["rgb"][keep], rgb[keep]) and np.array_equal(out["depth"][keep], depth[keep])
    assert out["area_px"] == int(out["mask"].sum())


def test_workspace_is_the_reachable_square():
    ws = S.workspace_mask(224)
    inside = np.round(world_to_pixel(np.array([[0.41, 0.41], [-0.41, -0.41], [0.0, 0.0]]))).astype(int)
    outside = np.round(world_to_pixel(np.array([[0.44, 0.0], [0.0, -0.44]]))).astype(int)
    assert all(ws[v, u] for u, v in inside) and not any(ws[v, u] for u, v in outside)


def test_empty_table_gives_empty_mask_and_no_box():
    rgb = np.zeros((64, 64, 3), np.uint8) + np.array(TABLE_RGB, np.uint8)
    out = S.segment(rgb)
    assert not out["mask"].any() and out["box"] is None and out["depth"] is None


@pytest.mark.parametrize("bad", [np.zeros((32, 32), np.uint8), np.zeros((32, 32, 3), np.float32),
                                 np.zeros((4, 4, 3), np.uint8), "image"])
def test_bad_images_are_refused(bad):
    with pytest.raises(ValueError, match="rgb must"):
        S.segment(bad)


def test_bad_depth_shape_is_refused():
    with pytest.raises(ValueError, match="depth must have the image's shape"):
        S.segment(np.zeros((32, 32, 3), np.uint8), np.zeros((16, 16), np.float32))

"""Checks of exercise 1 (fold metrics, paper section IV-B), worth 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's own
t2f_lite.sim.metrics) on seeded random inputs and records what it returns; the grader compares the
two records (t2f_lite/grading.py). Every call gets copies of the inputs.
"""
from __future__ import annotations

import types

import numpy as np

from t2f_lite.grading import Check, Recorder
from t2f_lite.sim import metrics

MPD_HINT = ("the property that failed: MPD is a mean distance in metres; look at what is averaged (one "
            "distance per particle) and which columns count (README, 'What to implement')")
IOU_HINT = ("the property that failed: IoU counts each pixel of the union once; look at how the "
            "union is formed (README, 'What to implement')")
REFLECT_HINT = ("the property that failed: a mirror image keeps the distance to the line and flips the "
                "side; look at how line_dir is normalised (notebook 01, section 9)")
FOLD_HINT = ("the property that failed: only the points on the pick's side of the perpendicular "
             "bisector move (your file gets the reference's reflect in this check); look at the fold "
             "line and the side test (notebook 01, section 5)")

REFERENCE = types.SimpleNamespace(mpd=metrics.mpd, mask_iou=metrics.mask_iou, reflect=metrics.reflect,
                                  fold_target=metrics.fold_target)


def _towel(rng: np.random.Generator, n_side: int = 12) -> np.ndarray:
    """A flat square particle grid (n_side**2, 2), side 0.36-0.44 m, at a random pose."""
    side = rng.uniform(0.36, 0.44)
    g = np.linspace(-side / 2, side / 2, n_side)
    xy = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    t = rng.uniform(0, 2 * np.pi)
    rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    return xy @ rot.T + rng.uniform(-0.1, 0.1, size=2)


def mpd_matches_reference(s, out: Recorder) -> None:
    for seed, n in [(0, 1), (1, 7), (2, 100), (3, 625)]:
        rng = np.random.default_rng(seed)
        a = rng.uniform(-0.3, 0.3, size=(n, 2))
        b = a + rng.normal(0, 0.02, size=(n, 2))
        out.close(s.mpd(a.copy(), b.copy()), atol=1e-9, rtol=1e-9,
                  what=f"mpd(a, b) with N={n} particles (seed {seed})", hint=MPD_HINT)


def mpd_edge_cases(s, out: Recorder) -> None:
    rng = np.random.default_rng(10)
    a = rng.uniform(-0.3, 0.3, size=(50, 2))
    out.close(s.mpd(a.copy(), a.copy()), atol=1e-12, what="mpd(a, a) of identical states", hint=MPD_HINT)
    a3 = np.concatenate([a, rng.uniform(0, 0.05, size=(50, 1))], axis=1)
    b3 = a3 + rng.normal(0, 0.01, size=a3.shape)
    out.close(s.mpd(a3.copy(), b3.copy()), atol=1e-9, rtol=1e-9, what="mpd of (N, 3) states (only x, y count)",
              hint="the z column (height) must not count: compare the first two columns only")
    a = np.zeros((4, 2))
    b = np.array([[0.03, 0.04], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])  # one particle 5 cm away
    out.close(s.mpd(a, b), atol=1e-12, what="mpd when one of 4 particles moved 5 cm (it is 1.25 cm)", hint=MPD_HINT)


def mask_iou_matches_reference(s, out: Recorder) -> None:
    for seed, shape, p in [(0, (8, 8), 0.5), (1, (224, 224), 0.3), (2, (31, 57), 0.7), (3, (64, 64), 0.05)]:
        rng = np.random.default_rng(seed)
        m1 = rng.random(shape) < p
        m2 = rng.random(shape) < p
        out.close(s.mask_iou(m1.copy(), m2.copy()), atol=1e-12, rtol=1e-9,
                  what=f"mask_iou of random {shape[0]}x{shape[1]} masks (seed {seed})", hint=IOU_HINT)
    m1 = np.zeros((40, 40), bool)
    m1[5:25, 5:25] = True
    m2 = np.zeros((40, 40), bool)
    m2[15:35, 15:35] = True  # 100 px overlap of two 400 px squares: 100 / 700
    out.close(s.mask_iou(m1, m2), atol=1e-12, what="mask_iou of two overlapping squares (it is 100 / 700)",
              hint=IOU_HINT)


def mask_iou_edge_cases(s, out: Recorder) -> None:
    empty = np.zeros((16, 20), bool)
    full = np.ones((16, 20), bool)
    out.close(s.mask_iou(empty.copy(), empty.copy()), what="mask_iou of two empty masks",
              hint="two empty masks agree perfectly (README): avoid 0 / 0")
    out.close(s.mask_iou(empty.copy(), full.copy()), what="mask_iou of an empty and a full mask")
    out.close(s.mask_iou(full.copy(), full.copy()), what="mask_iou of a mask with itself")
    rng = np.random.default_rng(5)
    m1 = (rng.random((30, 30)) < 0.4).astype(np.uint8)  # 0/1 integers, as cv2 returns masks
    m2 = (rng.random((30, 30)) < 0.4).astype(np.uint8)
    out.close(s.mask_iou(m1.copy(), m2.copy()), atol=1e-12, what="mask_iou of 0/1 uint8 masks",
              hint="0/1 integer masks must behave as booleans: turn them into bool before AND / OR")


def reflect_matches_reference(s, out: Recorder) -> None:
    for seed in range(4):
        rng = np.random.default_rng(seed)
        pts = rng.uniform(-0.3, 0.3, size=(int(rng.integers(1, 200)), 2))
        c = rng.uniform(-0.1, 0.1, size=2)
        d = rng.normal(size=2) * rng.uniform(0.1, 5.0)  # not a unit vector
        out.close(s.reflect(pts.copy(), c.copy(), d.copy()), atol=1e-9,
                  what=f"reflect(points, line_point, line_dir) (seed {seed}, |line_dir| != 1)", hint=REFLECT_HINT)
    pts = np.array([[1.0, 2.0], [-3.0, 0.5]])
    out.close(s.reflect(pts, np.zeros(2), np.array([1.0, 0.0])), atol=1e-12, what="reflect across the x axis",
              hint="across the x axis, (x, y) becomes (x, -y)")


def fold_target_matches_reference(s, out: Recorder) -> None:
    for seed in range(4):
        rng = np.random.default_rng(seed)
        pts = _towel(rng)
        corners = [0, 11, 143, 132]  # grid corners in order around the square
        k = int(rng.integers(4))
        cases = {
            "triangle fold (corner onto opposite corner)": (pts[corners[k]], pts[corners[(k + 2) % 4]]),
            "straight fold (edge onto opposite edge)": ((pts[corners[k]] + pts[corners[(k + 1) % 4]]) / 2,
                                                        (pts[corners[(k + 2) % 4]] + pts[corners[(k + 3) % 4]]) / 2),
            "random pick and place": (rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.2, 0.2, 2)),
        }
        for name, (pick, place) in cases.items():
            given = pts.copy()
            out.close(s.fold_target(given, pick.copy(), place.copy()), atol=1e-9,
                      what=f"fold_target for a {name} (seed {seed})", hint=FOLD_HINT)
            out.equal(bool(np.array_equal(given, pts)), what="fold_target leaves its input unchanged",
                      hint="fold_target modified its input array; return a new array instead")


def bad_input_raises(s, out: Recorder) -> None:
    a = np.zeros((5, 2))
    out.raises(ValueError, s.mpd, a, np.zeros((6, 2)), what="mpd of states with 5 and 6 particles")
    out.raises(ValueError, s.mask_iou, np.zeros((4, 4), bool), np.zeros((4, 5), bool),
               what="mask_iou of a 4x4 and a 4x5 mask")
    out.raises(ValueError, s.reflect, a, np.zeros(2), np.zeros(2), what="reflect with line_dir = (0, 0)")


CHECKS = [
    Check("mpd matches the reference", 2.0, mpd_matches_reference),
    Check("mpd edge cases (0, 3-D, known value)", 1.0, mpd_edge_cases),
    Check("mask_iou matches the reference", 2.0, mask_iou_matches_reference),
    Check("mask_iou edge cases (empty, full, uint8)", 1.0, mask_iou_edge_cases),
    Check("reflect matches the reference", 1.5, reflect_matches_reference),
    Check("fold_target matches the reference", 1.5, fold_target_matches_reference, provide=("reflect",)),
    Check("bad input raises ValueError", 1.0, bad_input_raises),
]

"""A correct answer to exercise 1, written with numpy (tests only: it must score full marks)."""
from __future__ import annotations

import numpy as np


def mpd(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape[0] != b.shape[0]:
        raise ValueError("different particle counts")
    return float(np.linalg.norm(a[:, :2] - b[:, :2], axis=1).mean())


def mask_iou(m1, m2):
    m1, m2 = np.asarray(m1).astype(bool), np.asarray(m2).astype(bool)
    if m1.shape != m2.shape:
        raise ValueError("mask shapes differ")
    union = np.logical_or(m1, m2).sum()
    return 1.0 if union == 0 else float(np.logical_and(m1, m2).sum() / union)


def reflect(points, line_point, line_dir):
    d = np.asarray(line_dir, float)
    if np.linalg.norm(d) == 0:
        raise ValueError("zero direction")
    d = d / np.linalg.norm(d)
    r = np.asarray(points, float)[:, :2] - line_point
    return line_point + 2 * (r @ d)[:, None] * d - r


def fold_target(points, pick_xy, place_xy):
    p, q = np.asarray(pick_xy, float), np.asarray(place_xy, float)
    c = (p + q) / 2
    normal = q - p  # the bisector's normal points from pick to place
    out = np.array(points, float)[:, :2]
    flap = (out - c) @ normal < 0
    out[flap] = reflect(out[flap], c, np.array([-normal[1], normal[0]]))
    return out

"""Exercise 1: fold metrics (paper section IV-B). Implement the four functions; see README.md.

Use numpy only. Grade with: python -m t2f_lite grade exercises/ex01_fold_metrics
"""
from __future__ import annotations

import numpy as np


def mpd(a: np.ndarray, b: np.ndarray) -> float:
    """Mean particle distance (metres) between two states (N, 2) or (N, 3) of the same particles.

    Compare the x, y columns only; raise ValueError when the particle counts differ.
    """
    raise NotImplementedError("mpd")


def mask_iou(m1: np.ndarray, m2: np.ndarray) -> float:
    """Intersection over union of two (H, W) masks; 1.0 when both are empty.

    Raise ValueError when the shapes differ.
    """
    raise NotImplementedError("mask_iou")


def reflect(points: np.ndarray, line_point: np.ndarray, line_dir: np.ndarray) -> np.ndarray:
    """Mirror points (N, 2) across the line through line_point (2,) with direction line_dir (2,).

    line_dir need not be a unit vector; raise ValueError when it is zero. Returns (N, 2).
    """
    raise NotImplementedError("reflect")


def fold_target(points: np.ndarray, pick_xy: np.ndarray, place_xy: np.ndarray) -> np.ndarray:
    """The ideal fold carrying pick_xy onto place_xy: reflect the pick side across the bisector.

    points: (N, 2). Returns a new (N, 2) array; the input is not modified.
    """
    raise NotImplementedError("fold_target")

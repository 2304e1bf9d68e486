"""Exercise 2: the instruction splitter (section III-C) and the Gaussian target (section III-E).

Implement the two functions; see README.md. Use `re` and numpy only.
Grade with: python -m t2f_lite grade exercises/ex02_instruction_and_heatmap
"""
from __future__ import annotations

import re  # noqa: F401  (you will want it)

import numpy as np


def split_instruction(text: str) -> tuple[str, str]:
    """Split an instruction at its first standalone "and" (any case) into (pick, place) segments.

    "and" inside a word (hand, band, ...) does not count; strip each segment. Raise ValueError when
    there is no standalone "and" or the text is empty.
    """
    raise NotImplementedError("split_instruction")


def gaussian_heatmap(uv: np.ndarray, size: int = 224, sigma_px: float | None = None) -> np.ndarray:
    """Ground-truth heatmap (size, size) float32: a Gaussian of peak 1 at pixel uv = (u, v).

    u is the column, v the row. sigma_px None: 5 px at 224, scaled with size (5 * size / 224).
    Raise ValueError for a non-finite centre.
    """
    raise NotImplementedError("gaussian_heatmap")

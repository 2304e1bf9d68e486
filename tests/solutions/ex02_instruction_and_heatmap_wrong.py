"""A subtly wrong answer to exercise 2 (tests only): it splits at the first substring "and" (so
"hand", "waistband" break it) and keeps sigma at 5 px whatever the image size."""
from __future__ import annotations

import numpy as np


def split_instruction(text):
    if not isinstance(text, str) or not text.strip():
        raise ValueError("an instruction must be a non-empty string")
    k = text.lower().find("and")
    if k < 0:
        raise ValueError(f"no 'and' in {text!r}")
    return text[:k].strip(), text[k + 3:].strip()


def gaussian_heatmap(uv, size=224, sigma_px=None):
    u, v = np.asarray(uv, dtype=np.float64).reshape(2)
    if not (np.isfinite(u) and np.isfinite(v)):
        raise ValueError("the heatmap centre must be finite")
    sigma = 5.0 if sigma_px is None else float(sigma_px)
    cols = np.exp(-0.5 * ((np.arange(size) - u) / sigma) ** 2)
    rows = np.exp(-0.5 * ((np.arange(size) - v) / sigma) ** 2)
    return np.outer(rows, cols).astype(np.float32)

"""Pixel diagnostics of a perception checkpoint:
`python -m t2f_lite bench pixels [--fast] [--checkpoint benchmark|full|PATH] [--n N] [--seed S]
[--split test|open]` (default: the benchmark checkpoint on the test splits, which it is held out of).

--split open: the open split of `evaluate --conditions open` (the same episodes: seed S, N episodes
per garment), run with the model acting at every step; at each step the expert's pick and place
pixels are computed on the model's own state (dataset.expert_pixels) and compared with the model's.
Per garment, for first steps (a flat garment) and for later steps (the state the model's earlier
folds left): the median and p90 pick and place errors (px, and the medians in mm on the table:
MM_PER_PX), the share of picks and of places over 10 px (the wrong part, often its mirror twin)
and the step count.

On N test demonstrations per condition (SI and UT; dataset.make_shard with seed S), per task: the
median distance (px at 224; 1 px = 4 mm) from the expert's pick / place pixel to the model's action
pixel (the heatmap argmax, eqs. 9-12) and to the peak of the grounding map G of the pick / place
phrase (grounding.py; the centre of its patch cell), both from diagnostics.pixel_distances. These are the
"median px" figures of the README's diagnostics: the success rates say whether a step worked, these
say by how much a peak missed and whether the decoder or the grounding map missed it.
"""
from __future__ import annotations

import numpy as np
import torch

from t2f_lite.data import language as L
from t2f_lite.data.dataset import expert_pixels, make_shard
from t2f_lite.data.protocol import CONDITIONS, EVAL_SEED_BASE, pixels_to_table
from t2f_lite.data.tasks import TASK_NAMES, open_plan
from t2f_lite.perception.model import load_model, predict
from t2f_lite.sim.camera import IMAGE_SIZE, VIEW_SPAN_M
from t2f_lite.sim.cloth import make_garment, pick_place
from t2f_lite.sim.garments import GARMENT_KINDS
from t2f_lite.sim.rendering import render
from t2f_lite.training.demos import demos_from_records
from t2f_lite.training.diagnostics import pixel_distances


MM_PER_PX = 1000.0 * VIEW_SPAN_M / IMAGE_SIZE     # a pixel's width on the table plane (4.02 mm at 224 px)


def _errors(rows: list[tuple[float, float]]) -> dict:
    """Median / p90 pick and place errors (px; the medians also in mm, MM_PER_PX) and the shares
    over 10 px of (pick, place) rows."""
    if not rows:
        return {"n": 0}
    e = np.asarray(rows)
    out = {"n": len(rows)}
    for j, key in enumerate(("pick", "place")):
        out[f"{key}_median_px"] = round(float(np.median(e[:, j])), 2)
        out[f"{key}_median_mm"] = round(float(np.median(e[:, j])) * MM_PER_PX, 1)
        out[f"{key}_p90_px"] = round(float(np.percentile(e[:, j], 90)), 2)
        out[f"{key}_over_10px"] = round(float(np.mean(e[:, j] > 10)), 3)
    return out


def open_split(model, episodes: int, seed: int) -> dict:
    """{garment: {"first": errors, "later": errors}} over `episodes` open-split episodes per garment
    (the module docstring; _errors' keys)."""
    table = {}
    for g in GARMENT_KINDS:
        rng = np.random.default_rng([seed, CONDITIONS.index("open"), GARMENT_KINDS.index(g)])
        first, later = [], []
        for k in range(episodes):
            gseed = EVAL_SEED_BASE + 1000 * seed + k
            steps = open_plan(g, gseed, rng)
            cloth = make_garment(g, gseed)
            for i, sub in enumerate(steps):
                rgb, depth = render(cloth)
                want = expert_pixels(cloth, sub, depth)
                out = predict(model, rgb, depth, L.instruction(sub.pick, sub.place, g))
                (first if i == 0 else later).append(tuple(float(np.linalg.norm(np.subtract(out[key], w)))
                                                          for key, w in zip(("pick", "place"), want)))
                pick_place(cloth, pixels_to_table(out["pick"], depth), pixels_to_table(out["place"], depth))
        table[g] = {"first": _errors(first), "later": _errors(later)}
    return table


def run(fast: bool = False, checkpoint: str | None = "benchmark", n: int = 200, seed: int = 7,
        split: str = "test") -> dict:
    """The figures as a dict. split "test": {condition: {task: {"n", "pick_median_px",
    "place_median_px", "g_pick_median_px", "g_place_median_px"}}}; split "open": open_split's table
    (n episodes per garment; --fast 3). Both with the checkpoint's name."""
    if split not in ("test", "open"):
        raise ValueError(f"--split must be test or open, got {split!r}")
    n = (3 if split == "open" else 20) if fast else n
    if not isinstance(n, int) or n < 1 or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"--n must be an integer >= 1 and --seed >= 0, got n={n!r} seed={seed!r}")
    torch.set_num_threads(1)
    model = load_model(checkpoint)
    if split == "open":
        return {"bench": "pixels", "split": "open", "checkpoint": str(checkpoint), "seed": seed,
                "episodes_per_garment": n, "table": open_split(model, n, seed)}
    table: dict = {}
    for cond in ("SI", "UT"):
        demos = demos_from_records(make_shard(cond, seed, 0, n))
        e = {k: (None if v is None else v.numpy()) for k, v in pixel_distances(model, demos).items()}
        table[cond] = {}
        for task in TASK_NAMES:
            sel = np.array([t == task for t in demos["task"]])
            if not sel.any():
                continue
            cell = {"n": int(sel.sum())}
            for key in ("pick", "place", "g_pick", "g_place"):
                if e[key] is not None:
                    cell[f"{key}_median_px"] = round(float(np.median(e[key][sel])), 2)
            table[cond][task] = cell
    return {"bench": "pixels", "split": "test", "checkpoint": str(checkpoint), "seed": seed, "n_per_condition": n,
            "table": table}

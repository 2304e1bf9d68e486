"""Pixel diagnostics of a perception checkpoint:
`python -m t2f_lite bench pixels [--fast] [--checkpoint benchmark|full|PATH] [--n N] [--seed S]`
(default: the benchmark checkpoint, the one the test splits are held out of).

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

from t2f_lite.data.dataset import make_shard
from t2f_lite.data.tasks import TASK_NAMES
from t2f_lite.perception.model import load_model
from t2f_lite.training.demos import demos_from_records
from t2f_lite.training.diagnostics import pixel_distances


def run(fast: bool = False, checkpoint: str | None = "benchmark", n: int = 200, seed: int = 7) -> dict:
    """The figures as a dict: {condition: {task: {"n", "pick_median_px", "place_median_px",
    "g_pick_median_px", "g_place_median_px"}}} and the checkpoint's name."""
    n = 20 if fast else n
    if not isinstance(n, int) or n < 1 or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"--n must be an integer >= 1 and --seed >= 0, got n={n!r} seed={seed!r}")
    torch.set_num_threads(1)
    model = load_model(checkpoint)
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
    return {"bench": "pixels", "checkpoint": str(checkpoint), "seed": seed, "n_per_condition": n,
            "table": table}

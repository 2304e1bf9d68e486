"""`python -m t2f_lite bench model [--fast]`: measured figures of the perception module.

- per shipped checkpoint (benchmark, full): infer_ms_per_step, the median wall time of
  `model.predict` (one observation, both heatmaps, argmax) on ONE core (torch.set_num_threads(1)),
  over many calls on real rendered observations, its p90, and the checkpoint file's size in MB;
- trainable_pct_dora: trainable parameters / all parameters of the model built with DoRA (r = 4 on
  the query and value projections of every attention layer of SigLIP-lite), in percent;
- n_params, n_trainable_dora; the same percentage for LoRA and IA3 for comparison.
A checkpoint that is missing is reported as null.
"""
from __future__ import annotations

import time

import numpy as np
import torch

from t2f_lite.data.dataset import make_shard
from t2f_lite.perception.model import CHECKPOINTS, build_model, load_model, predict
from t2f_lite.perception.peft import trainable_parameters
from t2f_lite.training.options import resolve_device


def infer_ms(model, demos: list[dict], calls: int) -> tuple[float, float]:
    """(median, p90) milliseconds of predict over `calls` calls cycling through demos, after a warm-up."""
    for d in demos[:2]:
        predict(model, d["rgb"], d["depth"], d["instruction"])
    times = []
    for k in range(calls):
        d = demos[k % len(demos)]
        t0 = time.perf_counter()
        predict(model, d["rgb"], d["depth"], d["instruction"])
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times)), 1000 * float(np.percentile(times, 90))


def run(fast: bool = False, device: str = "cpu") -> dict:
    """Measure; returns a dict of figures (see the module docstring). device: where the models run
    (options.resolve_device: "cpu", "cuda" or "auto")."""
    dev = resolve_device(device)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        demos = make_shard("SI", 0, 0, 4 if fast else 8)
        calls = 20 if fast else 200
        out: dict = {"threads": 1, "device": dev.type, "calls": calls, "checkpoints": {}}
        config = None
        for name, path in CHECKPOINTS.items():
            if not path.is_file():
                out["checkpoints"][name] = None
                continue
            model = load_model(name).to(dev)
            config = model.config
            median, p90 = infer_ms(model, demos, calls)
            out["checkpoints"][name] = {"file": path.name, "size_mb": round(path.stat().st_size / 2 ** 20, 2),
                                        "infer_ms_per_step": round(median, 2), "infer_ms_p90": round(p90, 2)}
        for kind in ("dora", "lora", "ia3"):
            t, n = trainable_parameters(build_model({**{k: v for k, v in (config or {}).items() if k != "vocab"},
                                                     "peft": kind}))
            out[f"trainable_pct_{kind}"] = round(100.0 * t / n, 3)
            if kind == "dora":
                out["n_params"], out["n_trainable_dora"] = n, t
        return out
    finally:
        torch.set_num_threads(threads)

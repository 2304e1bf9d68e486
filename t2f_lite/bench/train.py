"""`python -m t2f_lite [--threads N] bench train [--fast]`: where a training step's time goes.

The shipped architecture (model.DEFAULT_CONFIG, the quick recipe's model: fresh DoRA adapters,
fusion and decoders on the shipped frozen encoder), batch 16 of 224-px training demonstrations made
here, the step of train.run cut into its parts and timed with time.perf_counter (median ms over the
timed steps, after two warm-up steps):
- data: make_batch (unpacking the images, instructions, word dropout, Gaussian targets);
- encoder: model.features (the image and text towers with their DoRA adapters, the fusion of eqs.
  2-8, the grounding maps);
- decoders: the detail stem, both CUN decoders and the grounding prior (eqs. 9-12);
- losses: eq. 14 and the grounding losses;
- backward: loss.backward();
- optimiser: Adam's step.
Also the whole step's median and the steps per second it implies.
"""
from __future__ import annotations

import time

import numpy as np
import torch

from t2f_lite.data.dataset import make_shard
from t2f_lite.perception.model import build_model, frozen_backbone, grounding_prior
from t2f_lite.training.demos import demos_from_records
from t2f_lite.training.losses import grounding_loss, heatmap_loss, part_grounding_loss
from t2f_lite.training.options import default_threads, flushed_denormals
from t2f_lite.training.train import make_batch

PARTS = ("data", "encoder", "decoders", "losses", "backward", "optimiser")


@flushed_denormals()
def run(fast: bool = False) -> dict:
    """Measure; returns {"threads", "batch", "steps", "<part>_ms", "step_ms", "steps_per_s"}."""
    threads = default_threads()
    torch.set_num_threads(threads)
    demos = demos_from_records(make_shard("train", 0, 0, 32 if fast else 64))
    enc_cfg, backbone = frozen_backbone()
    model = build_model({"encoder": enc_cfg}, backbone, seed=0).train()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    k = model.config["grounding_parts"]
    times: dict = {p: [] for p in PARTS}
    steps = 4 if fast else 20
    for step in range(steps + 2):
        rng = np.random.default_rng([0, step, 2])
        idx = np.sort(rng.choice(len(demos["rgb"]), size=16, replace=False))
        t = [time.perf_counter()]
        x, ids, gp, gq, pick, place = make_batch(model, demos, idx, rng)
        t.append(time.perf_counter())
        fused_pick, fused_place, ground = model.features(x, ids)
        t.append(time.perf_counter())
        detail = model.detail(x)
        lp = grounding_prior(model.pick_decoder(fused_pick, detail, ground["pick"]), ground["pick"], model.prior)
        lq = grounding_prior(model.place_decoder(fused_place, detail, ground["place"]), ground["place"], model.prior)
        t.append(time.perf_counter())
        loss = heatmap_loss(lp, lq, gp, gq) + grounding_loss(model, ground, pick, place) \
            + part_grounding_loss(model, ground["patches"], demos, idx, k, rng)
        t.append(time.perf_counter())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t.append(time.perf_counter())
        opt.step()
        t.append(time.perf_counter())
        if step >= 2:
            for p, a, b in zip(PARTS, t[:-1], t[1:]):
                times[p].append(b - a)
    out = {"bench": "train", "threads": threads, "batch": 16, "steps": steps}
    out.update({f"{p}_ms": round(1000 * float(np.median(v)), 1) for p, v in times.items()})
    step_ms = 1000 * float(np.median(np.sum([times[p] for p in PARTS], axis=0)))
    out.update(step_ms=round(step_ms, 1), steps_per_s=round(1000 / step_ms, 2))
    return out

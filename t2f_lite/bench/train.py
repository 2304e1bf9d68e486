"""`python -m t2f_lite [--threads N] bench train [--fast] [--busy N]`: where a training step's time goes,
and how it slows when other processes share the CPU.

The shipped architecture (model.DEFAULT_CONFIG, the quick recipe's model: fresh DoRA adapters,
fusion and decoders on the shipped frozen encoder), batch 16 of 224-px training demonstrations made
here, the step of train.run (training/step.py) cut into its parts and timed with time.perf_counter
(median ms over the timed steps, after two warm-up steps):
- data: step.make_batch (unpacking the images, instructions, word dropout, Gaussian targets, the
  part captions);
- encoder (step.step_loss to its first mark): model.features (the image and text towers with their
  DoRA adapters, the fusion of eqs. 2-8, the grounding maps);
- decoders: model.heads (the detail stem, both CUN decoders and the grounding prior, eqs. 9-12);
- losses: eq. 14 and the grounding losses;
- backward: loss.backward();
- optimiser: Adam's step.
Also the whole step's median and the steps per second it implies.

--busy N: the same steps measured twice in one run, first on the idle machine, then with N
single-threaded busy-loop processes of its own running beside them (a browser or a second notebook
on a student's laptop). Each busy process stops by itself after BUSY_LIMIT_S and is stopped as soon
as the busy measurement ends. Reported: "idle" and "busy" (each the figures above), and
"busy_ratio", busy step_ms / idle step_ms, with the thread policy in force (cpu.py).
"""
from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import torch

from t2f_lite.cpu import default_threads, thread_policy
from t2f_lite.data.dataset import make_shard
from t2f_lite.perception.model import build_model, frozen_backbone
from t2f_lite.training.demos import demos_from_records
from t2f_lite.training.options import flushed_denormals
from t2f_lite.training.step import make_batch, step_loss
from t2f_lite.training.train import TRAIN_DEFAULTS, step_config

PARTS = ("data", "encoder", "decoders", "losses", "backward", "optimiser")
BUSY_LIMIT_S = 900          # a busy process ends by itself after this, whatever happens to the bench
MAX_BUSY = 8


def busy_processes(n: int, limit_s: float = BUSY_LIMIT_S) -> list[subprocess.Popen]:
    """n single-threaded busy loops (this interpreter, no imports), each ending by itself after
    limit_s seconds; stop them with stop_busy."""
    code = f"import time\nend = time.monotonic() + {float(limit_s)}\nwhile time.monotonic() < end:\n    pass\n"
    return [subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL) for _ in range(n)]


def stop_busy(procs: list[subprocess.Popen]) -> None:
    """Terminate the busy loops and wait for them."""
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run(fast: bool = False, busy: int = 0) -> dict:
    """Measure; returns {"threads", "batch", "steps", "<part>_ms", "step_ms", "steps_per_s"}, and with
    busy = N > 0 {"idle": those figures, "busy": the same with N busy processes beside, "busy_ratio"}."""
    if not isinstance(busy, int) or isinstance(busy, bool) or not 0 <= busy <= MAX_BUSY:
        raise ValueError(f"--busy takes the number of busy processes, 0 to {MAX_BUSY}, got {busy!r}")
    setup = _setup(fast)
    idle = _measure(*setup, fast)
    if busy == 0:
        return {"bench": "train", **idle, **thread_policy()}
    procs = busy_processes(busy)
    try:
        time.sleep(0.5)                               # the loops are running before the first step
        loaded = _measure(*setup, fast)
    finally:
        stop_busy(procs)
    return {"bench": "train", "busy_processes": busy, **thread_policy(), "idle": idle, "busy": loaded,
            "busy_ratio": round(loaded["step_ms"] / idle["step_ms"], 2)}


def _setup(fast: bool):
    """(threads, demonstrations, the frozen encoder's config and weights): loaded once per run."""
    threads = default_threads()
    torch.set_num_threads(threads)
    demos = demos_from_records(make_shard("train", 0, 0, 32 if fast else 64))
    return threads, demos, frozen_backbone()


@flushed_denormals()
def _measure(threads: int, demos: dict, encoder: tuple[dict, dict], fast: bool) -> dict:
    """The timed steps of a fresh model (the same seeds each call, so idle and busy do the same work)."""
    enc_cfg, backbone = encoder
    model = build_model({"encoder": enc_cfg}, backbone, seed=0).train()
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=TRAIN_DEFAULTS["lr"])
    sc = step_config(TRAIN_DEFAULTS)
    times: dict = {p: [] for p in PARTS}
    steps = 4 if fast else 20
    for step in range(steps + 2):
        rng = np.random.default_rng([0, step, 2])
        idx = np.sort(rng.choice(len(demos["rgb"]), size=TRAIN_DEFAULTS["batch"], replace=False))
        t = [time.perf_counter()]
        batch = make_batch(model, demos, idx, rng, sc)
        t.append(time.perf_counter())
        loss, _ = step_loss(model, batch, sc, mark=lambda name: t.append(time.perf_counter()))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        t.append(time.perf_counter())
        opt.step()
        t.append(time.perf_counter())
        if step >= 2:
            for p, a, b in zip(PARTS, t[:-1], t[1:]):
                times[p].append(b - a)
    out = {"threads": threads, "batch": TRAIN_DEFAULTS["batch"], "steps": steps}
    out.update({f"{p}_ms": round(1000 * float(np.median(v)), 1) for p, v in times.items()})
    step_ms = 1000 * float(np.median(np.sum([times[p] for p in PARTS], axis=0)))
    out.update(step_ms=round(step_ms, 1), steps_per_s=round(1000 / step_ms, 2))
    return out

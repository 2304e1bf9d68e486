"""Training the perception module (paper section III-E): frozen SigLIP-lite + adapters (DoRA by
default) + fusion + CUN decoders, Adam, the BCE heatmap loss of eq. 14 with the grounding terms
(step.py: the one training step). The command line is `python -m t2f_lite train`
(commands/train.py); measured runs: docs/experiments.md.

Two configurations, kept apart:
- the model's (model.DEFAULT_CONFIG: the architecture, what a checkpoint needs to load, the prior's
  inference weight included), stored as the checkpoint's "config";
- the training's (TRAIN_DEFAULTS, `train_config`: how it was trained), stored in the checkpoint's
  meta as "train_config". TRAIN_DEFAULTS are the quick recipe's train step (recipes.py): steps 1,300,
  batch 16 as in the paper, peak learning rate 2e-3 (the paper: 1e-4 for 100 epochs on a GPU; a CPU
  budget of minutes needs a larger step), seed 0, the part grounding loss on k = 3 other keypoints
  per image, the benchmark kind (only the train split: no unseen-task combination, no unseen wording;
  "full" may read the full and open splits too), the CPU.

- Data: training demonstrations of dataset.py (demos.py holds their images packed in memory). A
  fixed held-out slice (HELDOUT demonstrations, at most 5 % of them, drawn with the seed) is not
  trained on; its loss is measured every HELDOUT_EVERY steps.
- Step: step.make_batch and step.step_loss (word dropout UNK_PROB, the grounding terms weighted
  GROUNDING_WEIGHT); Adam with a WARMUP-step warm-up and cosine decay over the step budget.
- Loss curve: the checkpoint's meta "curve": {"every": CURVE_EVERY, "train": the training loss
  (eq. 14 + the grounding terms) averaged over each CURVE_EVERY steps, "heldout": [[step, loss],
  ...], "floor": losses.heatmap_loss_floor, the lowest value eq. 14 can reach, under which the
  grounding terms come on top}; notebook 06 draws it and splits the last held-out loss into its parts.
- Checkpoint: `out` is a model checkpoint (model.save_model) plus a "train_state" entry (optimizer,
  step, history), written atomically every train_config["save_every"] steps and at the end; running
  again with the same `out` resumes it (bit for bit; tested). Resuming with another budget continues
  on the cosine schedule of the new total, which makes a different run from one given that total
  from the start. The run is deterministic on CPU for a seed and thread count (batches come from
  numpy generators seeded by (seed, step)). Threads: the caller's (torch.set_num_threads; the
  command sets cpu.default_threads()).
- Fine-tuning (`init`): start from a perception checkpoint's weights instead of a backbone;
  init_config keeps its architecture and takes this run's TUNE_KEYS, none of which changes a
  parameter's shape.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import torch

from t2f_lite.data.dataset import BENCHMARK_SPLITS, TRAIN_SPLITS, check_train_split
from t2f_lite.io import load_torch
from t2f_lite.perception.model import DEFAULT_CONFIG, FORMAT, build_model, save_model, trainable_fraction
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names
from t2f_lite.training.losses import heatmap_loss_floor
from t2f_lite.training.options import check_run_options, flushed_denormals, progress_bar, resolve_device
from t2f_lite.training.step import make_batch, step_loss

QUICK_DEMOS = 3000           # the quick recipe's data (recipes.py): train's default folder
KINDS = {"benchmark": BENCHMARK_SPLITS, "full": TRAIN_SPLITS}      # a checkpoint kind -> the splits it reads
# the training configuration: the quick recipe's train step (module docstring)
TRAIN_DEFAULTS = {"steps": 1300, "batch": 16, "lr": 2e-3, "seed": 0, "grounding_parts": 3,
                  "kind": "benchmark", "device": "cpu", "save_every": 200}
UNK_PROB = 0.1               # word dropout (step.make_batch)
GROUNDING_WEIGHT = 1.0       # the weight of both grounding terms (step.step_loss)
WARMUP = 50                  # steps of linear warm-up before the cosine decay
HELDOUT, HELDOUT_EVERY = 64, 100    # held-out demonstrations (<= 5 % of the data) and how often they are scored
CURVE_EVERY = 50             # the recorded training curve: the mean loss of each 50 steps


def step_config(cfg: dict) -> dict:
    """What step.make_batch and step.step_loss read, from a training configuration."""
    return {"unk_prob": UNK_PROB, "grounding_parts": cfg["grounding_parts"], "grounding_loss": GROUNDING_WEIGHT}


def check_train_config(train_config: dict | None, demos: dict | None = None) -> dict:
    """TRAIN_DEFAULTS updated with train_config, checked before any work: unknown keys, the numeric
    options (options.check_run_options), the kind, the device, grounding_parts (0 to the named
    keypoints of the smallest garment besides pick and place); with demos also the splits the kind
    may read and, for grounding_parts > 0, the demonstrations' keypoints. A ValueError names what
    was wrong and what is allowed."""
    cfg = {**TRAIN_DEFAULTS, **(train_config or {})}
    unknown = sorted(set(cfg) - set(TRAIN_DEFAULTS))
    if unknown:
        raise ValueError(f"unknown training settings {', '.join(unknown)}; allowed: {', '.join(TRAIN_DEFAULTS)}")
    check_run_options(steps=cfg["steps"], batch=cfg["batch"], lr=cfg["lr"], save_every=cfg["save_every"],
                      seed=cfg["seed"])
    if cfg["kind"] not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {cfg['kind']!r}")
    resolve_device(cfg["device"])
    k = cfg["grounding_parts"]
    most = min(len(keypoint_names(g)) for g in GARMENT_KINDS) - 2      # keypoints besides pick and place
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or not 0 <= k <= most:
        raise ValueError(f"training setting 'grounding_parts' must be an integer between 0 and {most} (the named "
                         f"keypoints of the smallest garment besides the pick and place parts), got {k!r}")
    if demos is None:
        return cfg
    check_train_split(demos, "training", KINDS[cfg["kind"]])
    if k > 0 and "keypoints" not in demos:
        raise ValueError("training setting 'grounding_parts' > 0 needs the demonstrations' keypoint pixels "
                         "('keypoints'); make them with dataset.make_shard / `python -m t2f_lite dataset`, "
                         "or set grounding_parts=0")
    return cfg


def heldout_split(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(trained rows, held-out rows) of n demonstrations: min(HELDOUT, n // 20) rows drawn with the
    seed are held out (none below 20 demonstrations)."""
    k = min(HELDOUT, n // 20)
    held = np.sort(np.random.default_rng([seed, 7]).choice(n, size=k, replace=False)) if k else np.zeros(0, int)
    return np.setdiff1d(np.arange(n), held), held


@torch.no_grad()
def heldout_loss(model, demos: dict, held: np.ndarray, cfg: dict) -> float:
    """step_loss's total on the held-out rows, without word dropout, in eval mode, the same draws
    every time (batches of cfg["batch"])."""
    was = model.training
    model.eval()
    rng = np.random.default_rng([cfg["seed"], 11])
    sc = {**step_config(cfg), "unk_prob": 0.0}
    total = 0.0
    for a in range(0, len(held), cfg["batch"]):
        idx = held[a:a + cfg["batch"]]
        total += step_loss(model, make_batch(model, demos, idx, rng, sc), sc)[1]["total"] * len(idx)
    model.train(was)
    return total / len(held)


def loss_curve(history: list, heldout: list, size: int) -> dict:
    """The recorded curve (module docstring) from the per-step history [[step, loss], ...]."""
    h = np.array(history, dtype=np.float64).reshape(-1, 2)
    means = [round(float(h[a:a + CURVE_EVERY, 1].mean()), 5) for a in range(0, len(h), CURVE_EVERY)]
    return {"every": CURVE_EVERY, "train": means, "heldout": heldout, "floor": round(heatmap_loss_floor(size), 5)}


@flushed_denormals()
def run(demos: dict, out: str | os.PathLike, train_config: dict | None = None, model_config: dict | None = None,
        backbone: dict | None = None, init: dict | None = None, meta: dict | None = None, progress: bool = True):
    """Train (or resume) a perception model on in-memory demonstrations; returns the model.

    train_config: TRAIN_DEFAULTS overrides (check_train_config; checked before any work);
    model_config: model.DEFAULT_CONFIG overrides (peft, fusion, encoder sizes, prior, ...);
    backbone: a SigLIP-lite state dict (None: a random frozen encoder); init: a perception model
    state dict to start from (fine-tuning, init_config builds the matching model_config; a resumed
    run ignores it); meta: entries for the checkpoint's meta (the command, the data)."""
    cfg = check_train_config(train_config, demos)
    dev = resolve_device(cfg["device"])
    out = Path(out)
    resumed = load_torch(out) if out.is_file() else None
    if resumed is not None and (not isinstance(resumed, dict) or resumed.get("format") != FORMAT
                                or resumed.get("train_state") is None):
        raise ValueError(f"{out} exists and is not a resumable training checkpoint; choose another --out")
    model = build_model(model_config, backbone, cfg["seed"])
    if resumed is not None and (resumed["config"] != model.config or resumed["train_state"]["seed"] != cfg["seed"]):
        raise ValueError(f"{out} was trained with another config or seed; choose another --out")
    if init is not None and resumed is None:
        try:
            model.load_state_dict(init)
        except RuntimeError as exc:
            raise ValueError(f"the init weights do not match the config: {str(exc)[:300]}") from None
    model.to(dev)
    params = [p for p in model.parameters() if p.requires_grad]
    if not params:
        raise ValueError("nothing to train: the model has no trainable parameters")
    opt = torch.optim.Adam(params, lr=cfg["lr"])
    step, elapsed, history, heldout = 0, 0.0, [], []
    if resumed is not None:
        st = resumed["train_state"]
        model.load_state_dict(resumed["state_dict"])
        opt.load_state_dict(st["optimizer"])
        step, elapsed, history, heldout = st["step"], st["elapsed_s"], st["history"], st.get("heldout", [])
    trained, held = heldout_split(len(demos["rgb"]), cfg["seed"])
    steps, sc = cfg["steps"], step_config(cfg)
    bar = progress_bar(steps, "train", progress, initial=step)
    t0 = time.perf_counter() - elapsed
    t_pct = trainable_fraction(model)

    def save() -> None:
        m = {**(meta or {}), "kind": cfg["kind"], "steps": step, "elapsed_s": round(time.perf_counter() - t0, 1),
             "n_demos": len(trained), "n_heldout": len(held), "trainable_pct": t_pct,
             "train_config": {**cfg, "unk_prob": UNK_PROB, "grounding_loss": GROUNDING_WEIGHT, "warmup": WARMUP},
             "curve": loss_curve(history, heldout, model.encoder.cfg.image_size)}
        model.meta = m
        save_model(model, out, m, {"train_state": {"optimizer": opt.state_dict(), "step": step, "seed": cfg["seed"],
                                                   "elapsed_s": time.perf_counter() - t0, "history": history,
                                                   "heldout": heldout}})

    model.train()
    while step < steps:
        for g in opt.param_groups:
            g["lr"] = cfg["lr"] * min(1.0, (step + 1) / WARMUP) * 0.5 * (1 + math.cos(math.pi * step / steps))
        rng = np.random.default_rng([cfg["seed"], step, 2])
        idx = np.sort(trained[rng.choice(len(trained), size=min(cfg["batch"], len(trained)), replace=False)])
        loss, _ = step_loss(model, make_batch(model, demos, idx, rng, sc), sc)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        history.append([step, float(loss.detach())])
        bar.update(1)
        bar.set_postfix(loss=f"{float(loss.detach()):.5f}")
        if len(held) and (step % HELDOUT_EVERY == 0 or step == steps):
            heldout.append([step, round(heldout_loss(model, demos, held, cfg), 5)])
        if step % cfg["save_every"] == 0:
            save()
    bar.close()
    model.cpu()
    save()
    return model.eval()


ARCH_KEYS = ("peft", "fusion")                 # what --init takes from its checkpoint
TUNE_KEYS = ("prior", "mirror_detail")         # what a fine-tuning run sets (no parameter's shape changes)


def init_config(ckpt: dict, config: dict, path: str = "the init checkpoint") -> dict:
    """The model config of a fine-tuning run: the init checkpoint's config (architecture, encoder,
    vocabulary) with this run's TUNE_KEYS (the prior's weight, mirror_detail: neither changes a
    parameter's shape) from `config`.
    An architecture option in `config` (ARCH_KEYS) that differs from the checkpoint's raises a
    ValueError: the weights could not be loaded into it."""
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise ValueError(f"{path} is not a t2f_lite perception checkpoint (expected format {FORMAT!r})")
    if not isinstance(ckpt.get("config"), dict) or not isinstance(ckpt.get("state_dict"), dict):
        raise ValueError(f"{path} is damaged: it needs a 'config' dict and a 'state_dict'")
    base = ckpt["config"]
    for k in ARCH_KEYS:
        if k in config and config[k] != base.get(k, DEFAULT_CONFIG[k]):
            raise ValueError(f"--init {path} has {k} = {base.get(k)!r}, but this run asks for "
                             f"{config[k]!r}: fine-tuning keeps the checkpoint's architecture")
    return {**base, **{k: config[k] for k in TUNE_KEYS if k in config}}

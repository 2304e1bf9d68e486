"""Training the perception module (paper section III-E): frozen SigLIP-lite + adapters (DoRA by
default) + fusion + CUN decoders, Adam, the BCE heatmap loss of eq. 14 (losses.py). The command line
is `python -m t2f_lite train` (commands/train.py); measured runs: docs/experiments.md.

- Data: training demonstrations of dataset.py (seen tasks, seen wording), their images packed in
  memory (demos.py).
  Each step re-draws every instruction in SEEN wording from the demonstration's (pick part, place
  part, garment) (language.instruction(..., "seen")): more seen phrasings per image, same tasks.
  Word dropout: each word other than "and" becomes [UNK] with probability 0.1, so the model learns
  to ground an instruction from the words it knows (unseen words are [UNK] at test time).
- Loss: eq. 14 (losses.heatmap_loss) plus, for models with grounding maps, losses.grounding_loss
  times the config's "grounding_loss" weight (default 1): the BCE of the maps G_pick / G_place
  against the soft patch labels at the pick / place pixels, which keeps the maps grounded while the
  DoRA adapters train, and, with "grounding_parts" k (default 3), the same for k other named
  keypoints of each image in seen part captions (losses.part_grounding_loss). With the config's
  "prior" w (default 4) the heatmap logits include w log G (model.grounding_prior; grounding.py).
  The defaults (model.DEFAULT_CONFIG) are the shipped checkpoints' configuration.
- Relabelled queries (config "relabel" p, the full kind only): a row of the batch is, with
  probability p, asked about a random pair of its garment's named parts on the same image
  (relabel_queries), so one image supervises every part, not only its demonstration's step.
- Optimiser: Adam, lr 1e-3 (the paper: 1e-4 for 100 epochs on a GPU; a CPU budget of minutes needs
  a larger step), batch 16 as in the paper, a 50-step warm-up, cosine decay over the step budget.
- Checkpoint: `out` is a model checkpoint (model.save_model) plus a "train_state" entry (optimizer,
  step, history), written atomically every `save_every` steps and at the end; running again with the
  same `out` resumes it (bit for bit; tested). Resuming with another budget continues on the cosine
  schedule of the new total, which makes a different run from one given that total from the start.
  The run is deterministic on CPU for a seed and thread count (batches come from numpy generators
  seeded by (seed, step)).
- Device: "cpu", "cuda" or "auto" (cuda when torch sees one; options.resolve_device); the
  checkpoint is written with CPU tensors either way.
- Fine-tuning (`init`): start from a perception checkpoint's weights instead of a backbone;
  init_config keeps its architecture (ARCH_KEYS) and takes this run's options TUNE_KEYS, none of
  which changes a parameter's shape.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import torch

from t2f_lite.data import language as L
from t2f_lite.data.dataset import BENCHMARK_SPLITS, TRAIN_SPLITS, check_train_split
from t2f_lite.io import load_torch
from t2f_lite.perception.encoder import batch_rgbd, tokenize_batch
from t2f_lite.perception.model import DEFAULT_CONFIG, FORMAT, build_model, save_model, trainable_fraction
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names
from t2f_lite.training.losses import gaussian_batch, grounding_loss, heatmap_loss, part_grounding_loss
from t2f_lite.training.options import check_run_options, flushed_denormals, progress_bar, resolve_device

UNK_PROB = 0.1
QUICK_DEMOS, QUICK_STEPS = 3000, 1300     # the quick recipe's data and budget: train's defaults (recipes.py)
QUICK_LR = 2e-3                           # the quick recipe's peak learning rate (train's default: 1e-3)
KINDS = {"benchmark": BENCHMARK_SPLITS, "full": TRAIN_SPLITS}      # a checkpoint kind -> the splits it reads


def batch_instructions(demos: dict, idx: np.ndarray, rng: np.random.Generator, resample: bool = True,
                       parts: list[tuple[str, str]] | None = None) -> list[str]:
    """Seen-wording instructions for the demonstrations idx, re-drawn from their (pick, place)
    parts (or from `parts`, one pair per row); resample=False: the stored instructions."""
    if not resample:
        return [demos["instruction"][i] for i in idx]
    parts = [(demos["pick_part"][i], demos["place_part"][i]) for i in idx] if parts is None else parts
    return [L.instruction(p, q, demos["garment"][i], "seen", rng) for (p, q), i in zip(parts, idx)]


def relabel_queries(demos: dict, idx: np.ndarray, p: float, rng: np.random.Generator
                    ) -> tuple[list[tuple[str, str]], np.ndarray, np.ndarray]:
    """Relabelled queries (config "relabel" p): each row of the batch is, with probability p, asked
    about a random pair of its garment's named parts instead of its demonstration's own step:
    "Grasp the A and place it to the B" with A in sight (no fold covers it) and B != A, labelled
    with A's pixel and B's place pixel on the same image (dataset.keypoint_targets). One image then
    supervises every part the planner can name, on the states the plans reach. Returns the rows'
    (pick part, place part) pairs and pick / place pixels (B, 2)."""
    if "targets" not in demos or "covered" not in demos:
        raise ValueError("relabelled queries need every keypoint's place pixel and cover flag ('targets', "
                         "'covered'): regenerate the folder with `python -m t2f_lite dataset`")
    parts = [(demos["pick_part"][i], demos["place_part"][i]) for i in idx]
    pick, place = demos["pick"][idx].copy(), demos["place"][idx].copy()
    for j in np.flatnonzero(rng.random(len(idx)) < p):
        i = idx[j]
        names = keypoint_names(demos["garment"][i])
        free = [a for a in range(len(names)) if not demos["covered"][i, a]]
        if not free:
            continue
        a = int(rng.choice(free))
        b = int(rng.choice([k for k in range(len(names)) if k != a]))
        parts[j] = (names[a], names[b])
        pick[j], place[j] = demos["keypoints"][i, a], demos["targets"][i, b]
    return parts, pick, place


def word_dropout(ids: torch.Tensor, and_id: int, p: float, rng: np.random.Generator) -> torch.Tensor:
    """Each token other than [PAD] and "and" becomes [UNK] (id 1) with probability p."""
    if p <= 0:
        return ids
    drop = torch.from_numpy(rng.random(tuple(ids.shape)) < p) & (ids != 0) & (ids != and_id)
    return ids.masked_fill(drop, 1)


def make_batch(model, demos: dict, idx: np.ndarray, rng: np.random.Generator, unk_prob: float = UNK_PROB,
               resample: bool = True):
    """(x (B, 4, H, W), ids (B, T), gt_pick (B, H, W), gt_place (B, H, W), pick (B, 2), place (B, 2))
    of demonstrations idx: CPU tensors, the Gaussian targets of eq. 14 at the pick and place pixels
    (numpy), the queries relabelled with the config's "relabel" probability (relabel_queries)."""
    x = batch_rgbd(demos["rgb"][idx], demos["depth"][idx])
    p = float(model.config["relabel"])
    parts, pick, place = relabel_queries(demos, idx, p, rng) if p > 0 else (None, demos["pick"][idx],
                                                                              demos["place"][idx])
    texts = batch_instructions(demos, idx, rng, resample, parts)
    ids = word_dropout(tokenize_batch(texts, model.vocab, model.encoder.cfg.max_len), model.and_id,
                       unk_prob, rng)
    size = x.shape[-1]
    return (x, ids, gaussian_batch(torch.from_numpy(pick), size), gaussian_batch(torch.from_numpy(place), size),
            pick, place)


@flushed_denormals()
def run(demos: dict, out: str | os.PathLike, config: dict | None = None, backbone: dict | None = None,
        steps: int = QUICK_STEPS, seed: int = 0, batch: int = 16, lr: float = 1e-3, save_every: int = 200,
        progress: bool = True, threads: int = 2, meta: dict | None = None, init: dict | None = None,
        kind: str = "benchmark", device: str = "cpu"):
    """Train (or resume) a perception model on in-memory demonstrations; returns the model.

    config: DEFAULT_CONFIG overrides (peft, fusion, encoder sizes); backbone: a SigLIP-lite state dict
    (None: a random frozen encoder); init: a perception model state dict to start from (fine-tuning,
    init_config builds the matching config; a resumed run ignores it). Trains `steps` steps (the
    default: the quick recipe's budget). kind: "benchmark" (the default: only the train split, no
    unseen-task combination) or "full" (the train, full and open splits: every sub-task the planner
    can write); recorded in the checkpoint's meta. device: "cpu", "cuda" or "auto"."""
    check_run_options(steps=steps, batch=batch, lr=lr, save_every=save_every, threads=threads, seed=seed)
    dev = resolve_device(device)
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    check_train_split(demos, "training", KINDS[kind])
    torch.set_num_threads(threads)
    out = Path(out)
    model = build_model(config, backbone, seed)
    if init is not None:
        try:
            model.load_state_dict(init)
        except RuntimeError as exc:
            raise ValueError(f"the init weights do not match the config: {str(exc)[:300]}") from None
    model.to(dev)
    params = [p for p in model.parameters() if p.requires_grad]
    if not params:
        raise ValueError("nothing to train: the model has no trainable parameters")
    opt = torch.optim.Adam(params, lr=lr)
    step, elapsed, history = 0, 0.0, []
    if out.is_file():
        ck = load_torch(out)
        st = ck.get("train_state") if isinstance(ck, dict) else None
        if ck.get("format") != FORMAT or st is None:
            raise ValueError(f"{out} exists and is not a resumable training checkpoint; choose another --out")
        if ck["config"] != model.config or st["seed"] != seed:
            raise ValueError(f"{out} was trained with another config or seed; choose another --out")
        model.load_state_dict(ck["state_dict"])
        opt.load_state_dict(st["optimizer"])
        step, elapsed, history = st["step"], st["elapsed_s"], st["history"]
    n = len(demos["rgb"])
    bar = progress_bar(steps, "train", progress, initial=step)
    t0 = time.perf_counter() - elapsed
    t_pct = trainable_fraction(model)

    def save() -> None:
        m = {**(meta or {}), "kind": kind, "steps": step, "elapsed_s": round(time.perf_counter() - t0, 1),
             "n_demos": n, "seed": seed, "batch": batch, "lr": lr, "trainable_pct": t_pct}
        model.meta = m
        save_model(model, out, m, {"train_state": {"optimizer": opt.state_dict(), "step": step, "seed": seed,
                                                   "elapsed_s": time.perf_counter() - t0, "history": history}})

    if float(model.config["relabel"]) > 0 and kind != "full":
        raise ValueError("config 'relabel' > 0 pairs any two named parts, the unseen-task combinations included: "
                         "only the full kind (train --full) may use relabelled queries")
    if not 0 <= float(model.config["relabel"]) <= 1:
        raise ValueError(f"config 'relabel' is a probability in [0, 1], got {model.config['relabel']!r}")
    g_weight = float(model.config["grounding_loss"])
    n_parts = int(model.config["grounding_parts"])
    if n_parts > 0 and "keypoints" not in demos:
        raise ValueError("config 'grounding_parts' > 0 needs the demonstrations' keypoint pixels ('keypoints'); "
                         "make them with dataset.make_shard / `python -m t2f_lite dataset`, or set grounding_parts=0")
    most = min(len(keypoint_names(k)) for k in GARMENT_KINDS) - 2      # keypoints besides pick and place
    if not 0 <= n_parts <= most:
        raise ValueError(f"config 'grounding_parts' must be between 0 and {most} (the named keypoints of the "
                         f"smallest garment besides the pick and place parts), got {n_parts}")
    model.train()
    while step < steps:
        for g in opt.param_groups:
            g["lr"] = lr * min(1.0, (step + 1) / 50) * 0.5 * (1 + math.cos(math.pi * step / steps))
        rng = np.random.default_rng([seed, step, 2])
        idx = np.sort(rng.choice(n, size=min(batch, n), replace=False))
        *tensors, pick, place = make_batch(model, demos, idx, rng)
        x, ids, gp, gq = (t.to(dev) for t in tensors)
        lp, lq, ground = model(x, ids, return_grounding=True)
        loss = heatmap_loss(lp, lq, gp, gq)
        if ground is not None and g_weight > 0:
            loss = loss + g_weight * grounding_loss(model, ground, pick, place)
            if n_parts > 0:
                loss = loss + g_weight * part_grounding_loss(model, ground["patches"], demos, idx, n_parts, rng)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        history.append([step, float(loss.detach())])
        bar.update(1)
        bar.set_postfix(loss=f"{float(loss.detach()):.5f}")
        if step % save_every == 0:
            save()
    bar.close()
    model.cpu()
    save()
    return model.eval()


ARCH_KEYS = ("peft", "fusion", "grounding")     # what --init takes from its checkpoint
# what a fine-tuning run sets (none of them changes a parameter's shape)
TUNE_KEYS = ("grounding_loss", "grounding_parts", "prior", "mirror_detail", "relabel")


def init_config(ckpt: dict, config: dict, path: str = "the init checkpoint") -> dict:
    """The config of a fine-tuning run: the init checkpoint's config (architecture, encoder,
    vocabulary) with this run's options TUNE_KEYS (the losses, the prior, mirror_detail: none of
    them changes a parameter's shape) from `config`.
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



"""DAgger's data step: the expert's labels on the states the model's own folds leave (a stated
addition to the expert demonstrations of section III-E; Ross, Gordon and Bagnell 2011, "A
reduction of imitation learning and structured prediction to no-regret online learning").

The model rolls out training episodes; at each step it acts (model.predict, then the protocol's
pixel -> table mapping and pick_place), and the state it acts on is recorded with the expert's
pick and place pixels for the same sub-task (dataset.expert_pixels). Aggregating these records
with the expert data and retraining is one DAgger iteration (`train --full --data EXPERT DAGGER`).

Stated choices:
- Episodes: drawn as dataset.make_shard draws them (dataset.episode_plan) for the condition, from
  the generator keyed (seed, condition, shard, STREAM): make_shard's key with a fourth entry, so the
  garments and plans are not those of the expert folder of the same seed. Conditions: "full" and
  "open" (the full checkpoint's splits) and "train" (the benchmark's; its unseen-task steps are
  executed by the expert, as under the protocol's SI, and never recorded: dataset.kept).
- The first step is not recorded: its state is the flat garment, the same distribution as the
  expert data's first steps whatever the model does; the targets are the later steps. The model
  still acts on it, so the later states are its own.
- A step whose pick part the model's folds buried is not recorded: covered on the model's state
  (cloth.is_covered) but not on the expert's state at the same step of the same plan (the expert
  runs the plan beside the model). The plan expected that part in sight; the camera sees another
  layer there. A part covered on both is recorded: the tasks' own plans grasp such stacks (DSF's and
  TF's second steps pick the corner or leg the first fold laid a layer on, as the expert data do).
  The model still acts on a skipped step and the episode goes on.
- Instructions: seen wording (language.instruction, drawn from the episode generator); the model
  acts on the same instruction the record keeps.
- Deterministic for (checkpoint file, seed, condition, n): every shard runs the model with one
  torch thread, whatever the number of workers.

On disk: exactly dataset.generate's folder (npz shards, index.json written last), the records'
condition the one given (a training split, so dataset.check_train_split accepts the folder for the
full kind), each index row with the model's own pixels on that state beside the expert's
("model_pick", "model_place": [u, v]), and a "dagger" entry: the checkpoint as given, its file, its
SHA-256, the stream.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from t2f_lite.data import language as L
from t2f_lite.data.dataset import (CONDITIONS, SHARD_SIZE, TRAIN_SPLITS, episode_plan, kept,
                                   expert_pixels, keypoint_pixels, keypoint_targets, run_shards,
                                   write_index, write_shard)
from t2f_lite.data.protocol import pixels_to_table
from t2f_lite.io import sha256
from t2f_lite.data.tasks import oracle_action
from t2f_lite.perception.model import PerceptionModel, checkpoint_path, load_model, predict
from t2f_lite.sim.cloth import copy_cloth, is_covered, make_garment, pick_place
from t2f_lite.sim.rendering import render

STREAM = 1          # the fourth entry of the episode generator's key (make_shard's has three)
MAX_EPISODES_PER_DEMO = 50   # a shard gives up when its rollouts leave (almost) nothing to record


def rollout(model: PerceptionModel, task: str, garment: str, steps: tuple, seed: int, condition: str,
            rng: np.random.Generator) -> list[dict]:
    """One episode acted by the model from garment seed `seed`: the records of the states it
    reached (the module docstring: not the first step, not a pick part the model's folds buried,
    not a step the condition does not keep), in dataset.episode's record format plus instruction,
    task, garment, condition, seed and the model's own pixels ("model_pick", "model_place")."""
    size = model.encoder.cfg.image_size
    cloth = make_garment(garment, seed)
    expert = copy_cloth(cloth)                     # the plan run by the expert, step by step beside it
    out = []
    for i, sub in enumerate(steps):
        buried = is_covered(cloth, cloth.keypoints[sub.pick]) and not is_covered(expert, expert.keypoints[sub.pick])
        pick_place(expert, *oracle_action(expert, sub))
        rgb, depth = render(cloth, size)
        if not kept(condition, sub):             # an unseen-task step of "train": the expert's
            pick_place(cloth, *oracle_action(cloth, sub))
            continue
        text = L.instruction(sub.pick, sub.place, garment, "seen", rng)
        act = predict(model, rgb, depth, text)
        if i > 0 and not buried:
            pick_px, place_px = expert_pixels(cloth, sub, depth)
            targets, covered = keypoint_targets(cloth, depth)
            out.append({"rgb": rgb, "depth": depth, "pick": pick_px, "place": place_px,
                        "keypoints": keypoint_pixels(cloth, size), "targets": targets, "covered": covered,
                        "sub": sub, "step": i, "instruction": text, "task": task, "garment": garment,
                        "condition": condition, "seed": seed,
                        "model_pick": act["pick"], "model_place": act["place"]})
        pick_place(cloth, pixels_to_table(act["pick"], depth), pixels_to_table(act["place"], depth))
    return out


def make_shard(model: PerceptionModel, condition: str, seed: int, shard: int, n: int) -> list[dict]:
    """n records of shard `shard`: the model's rollouts of make_shard's episode plans, from the
    generator keyed (seed, condition, shard, STREAM)."""
    rng = np.random.default_rng([int(seed), CONDITIONS.index(condition), int(shard), STREAM])
    demos: list[dict] = []
    k = 0
    while len(demos) < n:
        if k >= MAX_EPISODES_PER_DEMO * n:
            raise ValueError(f"DAgger shard {shard}: {k} {condition} episodes left only {len(demos)} "
                             f"recordable states of the {n} asked (every later pick part buried?)")
        task, garment, steps, gseed = episode_plan(condition, shard, k, rng)
        k += 1
        demos.extend(rollout(model, task, garment, steps, gseed, condition, rng)[:n - len(demos)])
    return demos


_MODELS: dict = {}      # (checkpoint file, SHA-256) -> model: loaded once, inherited by forked workers


def _write_shard(args: tuple) -> list[dict]:
    out_dir, key, condition, seed, shard, n = args
    torch.set_num_threads(1)
    if key not in _MODELS:
        _MODELS[key] = load_model(key[0])
    demos = make_shard(_MODELS[key], condition, seed, shard, n)
    rows = write_shard(out_dir, shard, demos)
    for row, d in zip(rows, demos):
        row.update(model_pick=[float(v) for v in d["model_pick"]],
                   model_place=[float(v) for v in d["model_place"]])
    return rows


def generate(checkpoint: str | os.PathLike, out_dir: str | os.PathLike, n: int, seed: int = 0,
             condition: str = "full", workers: int = 2, progress: bool = True) -> Path:
    """n DAgger records (the module docstring) of the perception checkpoint `checkpoint` ("full",
    "benchmark" or a path) rolled out on `condition`'s training episodes (full | open | train),
    written to out_dir in dataset.generate's format; returns out_dir. Shards are made in `workers`
    forked processes, one torch thread each."""
    if condition not in TRAIN_SPLITS:
        raise ValueError(f"DAgger rolls out training episodes: condition must be one of "
                         f"{', '.join(TRAIN_SPLITS)}, got {condition!r}")
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"the DAgger seed must be an integer >= 0, got {seed!r}")
    if not isinstance(workers, (int, np.integer)) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    path = str(checkpoint_path(checkpoint).resolve())
    key = (path, sha256(path))
    if key not in _MODELS:
        _MODELS[key] = load_model(path)          # a ValueError here if it is not a perception checkpoint
    size = _MODELS[key].encoder.cfg.image_size
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(str(out), key, condition, seed, s, min(SHARD_SIZE, n - s * SHARD_SIZE))
            for s in range((n + SHARD_SIZE - 1) // SHARD_SIZE)]
    threads = torch.get_num_threads()
    try:
        records = run_shards(_write_shard, jobs, workers, f"DAgger ({condition})", progress)
    finally:
        torch.set_num_threads(threads)           # in-process shards set one thread
    provenance = {"checkpoint": str(checkpoint), "checkpoint_file": path,
                  "checkpoint_sha256": key[1], "stream": STREAM}
    write_index(out, size, condition, seed, [(f"shard_{j[4]:05d}.npz", j[5]) for j in jobs], records,
                dagger=provenance)
    return out

"""Recipes (paper section III-E, training; section IV, evaluation): every command that makes a
perception checkpoint from nothing, data and pretraining included, then the evaluation its model
card reports. `python -m t2f_lite recipe NAME [--out DIR] [--dry-run]` runs one (commands/recipe.py).

- quick: the paper's setting, fast. The shipped frozen SigLIP-lite encoder (the paper too freezes a
  pretrained encoder) with fresh DoRA adapters, fusion and decoders, trained on 3,000 fresh
  training demonstrations for 1,300 steps at a peak learning rate of 2e-3 (`train`'s defaults,
  train.TRAIN_DEFAULTS; 2e-3 measured better than 1e-3 for a budget this short, docs/experiments.md). A
  student's run: about ten minutes on a 2-core laptop (t2f_lite/assets/quick.json has the time of
  each command).
- benchmark: the shipped benchmark checkpoint (t2f_lite/assets/benchmark.pt), its stages as they
  were run: 16,000 training demonstrations, SigLIP-lite pretrained 595 steps, 8,498 steps of
  training without the grounding prior, the part grounding loss and the mirror-blind stem, then
  two fine-tuning rounds with them (3,722 and 4,511 steps at lr 3e-4). Those stages were stopped
  by wall-clock budgets (3.5, 65, 35 and 25 minutes) at the step counts written here.
- full: the shipped full checkpoint (t2f_lite/assets/full.pt): the benchmark recipe, then the
  full and open data and 5,000 steps of fine-tuning on them.

A recipe is a list of command lines with "{out}" for its folder; each line writes out every value
that differs from the command's defaults (the learning rate of 1e-3 of the benchmark and full stages
included: it was train's default when they ran); run_recipe runs them one by one
in subprocesses (each with the whole machine), times each, and writes {out}/recipe.json (the
commands, the seconds of each, the total) atomically after every command, so an interrupted
recipe shows how far it went. Run again, it goes on: a `dataset` folder with its index is complete
and is not made again, and `train` and `pretrain` resume their --out.
"""
from __future__ import annotations

import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

from t2f_lite.io import write_json

BENCHMARK_STAGES = [
    "python -m t2f_lite dataset --out {out}/train16k --n 16000 --seed 0",
    "python -m t2f_lite pretrain --data {out}/train16k --out {out}/siglip_lite.pt --steps 595 --seed 0",
    "python -m t2f_lite --threads 1 train --data {out}/train16k --init {out}/siglip_lite.pt "
    "--set prior=0 grounding_parts=0 mirror_detail=false --steps 8498 --lr 1e-3 --seed 0 --out {out}/stage1.pt",
    "python -m t2f_lite --threads 1 train --data {out}/train16k --init {out}/stage1.pt --lr 3e-4 --steps 3722 "
    "--seed 0 --out {out}/stage2.pt",
    "python -m t2f_lite train --data {out}/train16k --init {out}/stage2.pt --lr 3e-4 --steps 4511 --seed 1 "
    "--out {out}/benchmark.pt",
]
RECIPES = {
    "quick": [
        "python -m t2f_lite dataset --out {out}/train3k --n 3000 --seed 0",
        "python -m t2f_lite train --data {out}/train3k --out {out}/quick.pt",           # train's defaults
        "python -m t2f_lite evaluate --checkpoint {out}/quick.pt --episodes 20 --json --out {out}/quick_eval.json",
    ],
    "benchmark": BENCHMARK_STAGES + [
        "python -m t2f_lite evaluate --checkpoint {out}/benchmark.pt --episodes 50 --json "
        "--out {out}/benchmark_eval.json",
    ],
    "full": BENCHMARK_STAGES + [
        "python -m t2f_lite dataset --out {out}/full8k --n 8000 --seed 1 --condition full",
        "python -m t2f_lite dataset --out {out}/full4k_noise6 --n 4000 --seed 2 --condition full --noise-mm 6",
        "python -m t2f_lite dataset --out {out}/open12k --n 12000 --seed 4 --condition open",
        "python -m t2f_lite --threads 1 train --full --data {out}/full8k {out}/full4k_noise6 {out}/open12k "
        "--init {out}/benchmark.pt --steps 5000 --lr 1e-3 --seed 0 --out {out}/full.pt",
        "python -m t2f_lite evaluate --checkpoint {out}/full.pt --conditions open --episodes 50 --json "
        "--out {out}/full_eval.json",
    ],
}


def recipe_commands(name: str, out: str | os.PathLike | None = None) -> list[str]:
    """The command lines of recipe `name` (quick | benchmark | full), "{out}" replaced by `out`
    (default runs/<name>); as the model cards list them with out = "runs/<name>"."""
    if name not in RECIPES:
        raise ValueError(f"unknown recipe {name!r}; allowed: {', '.join(RECIPES)}")
    out = f"runs/{name}" if out is None else str(out)
    return [c.replace("{out}", out) for c in RECIPES[name]]


def command_name(argv: list[str]) -> str:
    """The t2f_lite command of a recipe line's argv ("python -m t2f_lite [--threads N] <command> ...")."""
    rest = argv[3:]
    return rest[2] if rest[:1] == ["--threads"] else rest[0]


def _made(argv: list[str]) -> bool:
    """A `dataset` line whose folder is complete (it has its index, written last)."""
    return command_name(argv) == "dataset" and (Path(argv[argv.index("--out") + 1]) / "index.json").is_file()


def run_recipe(name: str, out: str | os.PathLike | None = None, dry_run: bool = False) -> dict:
    """Run recipe `name` into `out` (default runs/<name>): every command in a subprocess of this
    interpreter, in order, stopping at the first that fails (a RuntimeError names it). Returns
    {"recipe", "commands", "seconds" (one per command run), "total_s"}, also written to
    <out>/recipe.json. dry_run: return the commands, run nothing, write nothing."""
    commands = recipe_commands(name, out)
    record = {"recipe": name, "commands": commands, "seconds": [], "total_s": 0.0}
    if dry_run:
        return record
    folder = Path(f"runs/{name}" if out is None else out)
    folder.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    for text in commands:
        argv = shlex.split(text)
        skip = _made(argv)
        print(f"$ {text}" + ("   (exists: skipped)" if skip else ""), flush=True)
        t0 = time.perf_counter()
        if not skip:
            rc = subprocess.call([sys.executable] + argv[1:])
            if rc != 0:
                raise RuntimeError(f"recipe {name}: `{text}` exited with status {rc}")
        record["seconds"].append(round(time.perf_counter() - t0, 1))
        record["total_s"] = round(time.perf_counter() - t_all, 1)
        write_json(folder / "recipe.json", record)
    return record

"""The ablations in miniature (paper section IV-E, tables II and III).

`python -m t2f_lite ablate` (commands/ablate.py) runs `ablate` below; measured tables:
docs/experiments.md.

Every cell is the quick recipe (training/recipes.py: the shipped architecture, model.DEFAULT_CONFIG,
trained as train.TRAIN_DEFAULTS says from the frozen encoder on the same training demonstrations and
seed) with one axis changed, then protocol.evaluate with K >= 10 episodes per
task and condition. The cells:
- table III (PEFT on the frozen SigLIP-lite, cross-attention fusion): none / LoRA / IA3 / DoRA / full
  fine-tuning;
- table II (backbone x fusion, DoRA): the shipped sigmoid-pretrained encoder + cross-attention (the
  DoRA row), + transformer fusion, a softmax (CLIP) pretrained encoder + cross-attention (pretrained
  here with the shipped encoder's recipe, 595 steps, unless --softmax-backbone is given), a random
  frozen encoder + cross-attention.
Each condition's step success is printed with its Wilson 95 % interval and step count
(protocol.average_cell): where two cells' intervals overlap, the budget cannot tell them apart.
Beside the tables, a finer measure: the median pick / place pixel error on fixed SI and UT test
demonstrations (`pixel_table`). Nothing is tuned per cell.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from t2f_lite.data.dataset import make_shard
from t2f_lite.data.protocol import evaluate, sr_text
from t2f_lite.data.tasks import TASK_NAMES
from t2f_lite.io import write_json
from t2f_lite.perception.model import frozen_backbone, model_policy, trainable_fraction
from t2f_lite.training import pretrain, train
from t2f_lite.training.demos import demos_from_records
from t2f_lite.training.diagnostics import pixel_errors

CONDITIONS = ("SI", "UI", "UT")


def _avg15(table: dict) -> float:
    return float(np.mean([table[c][t]["sr"] for c in CONDITIONS for t in TASK_NAMES]))


def _cond(cell: dict) -> str:
    return f"{sr_text(cell)} (n {cell['n_steps']})"


def heldout_demos(n: int = 96, seed: int = 0, size: int = 224) -> dict:
    """n SI and n UT test demonstrations (dataset.make_shard, seed `seed`, size x size px), as
    demos.load_demos dictionaries."""
    out = {}
    for cond in ("SI", "UT"):
        rows = [r for k in range(-(-n // 64)) for r in make_shard(cond, seed, k, min(64, n - 64 * k), size)]
        out[cond] = demos_from_records(rows)
    return out


def pixel_table(model, tests: dict) -> dict:
    """{condition: diagnostics.pixel_errors(model, demos)} for the test demonstrations of heldout_demos."""
    return {cond: pixel_errors(model, demos) for cond, demos in tests.items()}


def _pixel_lines(results: dict) -> list[str]:
    rows = [k for k in CELLS if k in results and "pixels" in results[k]]
    if not rows:
        return []
    lines = ["", "Median pixel errors (pick / place, px; 1 px = 4 mm) on 96 SI and 96 UT test demonstrations:",
             "", "| cell | SI pick | SI place | UT pick | UT place |", "|---|---|---|---|---|"]
    for k in rows:
        px = results[k]["pixels"]
        lines.append(f"| {NAMES[k]} | {px['SI']['pick_median_px']:.1f} | {px['SI']['place_median_px']:.1f} | "
                     f"{px['UT']['pick_median_px']:.1f} | {px['UT']['place_median_px']:.1f} |")
    return lines


NAMES = {"none": "PEFT none (frozen)", "lora": "PEFT LoRA", "ia3": "PEFT IA3", "dora": "DoRA (the quick recipe)",
         "full": "full fine-tuning", "transformer": "transformer fusion", "softmax": "softmax backbone",
         "random": "random frozen backbone"}


def markdown(results: dict, episodes: int, seed: int, n_demos: int) -> str:
    """Tables II and III from {cell name: result}: per condition the step success with its Wilson
    95 % interval and step count, the mean of the 15 task-condition cells, the trainable share."""
    d = train.TRAIN_DEFAULTS
    lines = ["# Ablations in miniature (tables II and III)", "",
             f"Each cell: the quick recipe with one axis changed ({d['steps']} steps, seed {seed}, {n_demos} "
             f"training demonstrations, batch {d['batch']}, Adam lr {d['lr']:g}), then `protocol.evaluate` with {episodes} "
             "episodes per task and condition unless the row says otherwise. Step success (%) [Wilson 95 % "
             "interval] (n policy steps) per condition; Avg = mean of the 15 task-condition cells.", "",
             "| table | cell | trainable % | episodes | SI | UI | UT | Avg |", "|---|---|---|---|---|---|---|---|"]
    for key in CELLS:
        if key in results:
            r, t = results[key], results[key]["table"]
            table = "II" if key in ("transformer", "softmax", "random") else ("II, III" if key == "dora" else "III")
            lines.append(f"| {table} | {NAMES[key]} | {r['trainable_pct']:.2f} | {r.get('episodes', episodes)} | " + " | ".join(
                _cond(t[c]["avg"]) for c in CONDITIONS) + f" | {_avg15(t):.1f} |")
    lines += _pixel_lines(results)
    return "\n".join(lines + [""])


# cell -> (peft, fusion, backbone)
CELLS = {"dora": ("dora", "cross", "sigmoid"), "none": ("none", "cross", "sigmoid"),
         "lora": ("lora", "cross", "sigmoid"), "ia3": ("ia3", "cross", "sigmoid"),
         "full": ("full", "cross", "sigmoid"), "transformer": ("dora", "transformer", "sigmoid"),
         "softmax": ("dora", "cross", "softmax"), "random": ("dora", "cross", "random")}
MIN_EPISODES = 10


def check_cells(cells: list[str], episodes: int) -> None:
    """ValueError for an unknown or empty cell list, or fewer than MIN_EPISODES episodes (before any work)."""
    unknown = [c for c in cells if c not in CELLS]
    if unknown or not cells:
        raise ValueError(f"unknown or no --cells {' '.join(unknown)}; allowed: {' '.join(CELLS)}")
    if not isinstance(episodes, int) or episodes < MIN_EPISODES:
        raise ValueError(f"--episodes must be >= {MIN_EPISODES} per task and condition (fewer cannot separate "
                         f"cells), got {episodes}")


def ablate(demos: dict, episodes: int, seed: int, workdir: str | Path, cells: list[str], threads: int = 2,
           softmax_backbone: str | None = None) -> dict:
    """Train and evaluate every cell (module docstring); returns {cell: result}. Results are cached
    in workdir/results.json (a cell already there is not rerun), checkpoints in workdir/<cell>.pt.
    softmax_backbone: a softmax-pretrained encoder's path, else one is pretrained here (595 steps,
    into workdir/siglip_softmax.pt)."""
    check_cells(cells, episodes)
    work = Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    enc_cfg, sig = frozen_backbone()
    backbones = {"sigmoid": sig, "random": None}
    if "softmax" in cells:
        path = softmax_backbone or str(work / "siglip_softmax.pt")
        if softmax_backbone is None:
            pretrain.run(demos, path, steps=595, seed=seed, loss="softmax", threads=threads)
        backbones["softmax"] = pretrain.load_backbone(path)[1]
    results_path = work / "results.json"
    results = json.loads(results_path.read_text()) if results_path.is_file() else {}
    tests = heldout_demos(seed=seed)
    for key in cells:
        if key in results:
            continue
        peft, fusion, bb = CELLS[key]
        t0 = time.perf_counter()
        model = train.run(demos, work / f"{key}.pt", {"seed": seed}, {"peft": peft, "fusion": fusion, "encoder": enc_cfg},
                          backbones[bb], meta={"command": f"python -m t2f_lite ablate --cells {key} --seed {seed}"})
        table = evaluate(model_policy(model), episodes=episodes, seed=seed, progress=True)
        results[key] = {"table": table, "steps": model.meta["steps"], "episodes": episodes,
                        "trainable_pct": trainable_fraction(model), "seconds": round(time.perf_counter() - t0, 1),
                        "pixels": pixel_table(model, tests)}
        write_json(results_path, results)
        print(f"{key}: " + ", ".join(f"{c} {_cond(table[c]['avg'])}" for c in CONDITIONS))
    return results

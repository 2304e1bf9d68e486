"""`python -m t2f_lite evaluate`: score a policy with the benchmark protocol (data/protocol.py).

`python -m t2f_lite evaluate [--policy model|oracle|random] [--checkpoint benchmark|full|PATH]
[--noise-px SIGMA] [--episodes K] [--seed S] [--conditions SI UI UT open] [--tasks DSF ...] [--json]
[--out FILE.json] [--device cpu|cuda|auto]`

Every cell carries its step success "sr", the Wilson 95 % interval "sr_ci" and the step count
"n_steps", "sr_first" (each episode's first policy step), MPD, MIoU, the episode success and the
paper's count (data/protocol.py); the markdown table shows each SR with its interval.

The model policy uses the benchmark checkpoint by default: it never saw the unseen-task
combinations or the unseen wording, so its SI / UI / UT figures are held-out results. Which
checkpoint was scored, and what it was trained on, is printed to stderr (the JSON on stdout is the
table alone).
"""
from __future__ import annotations

import argparse
import json
import sys

from t2f_lite.commands.common import first_paragraph
from t2f_lite.data.protocol import (
    BENCHMARK_CONDITIONS,
    CONDITIONS,
    evaluate,
    markdown,
    noisy_oracle_policy,
    oracle_policy,
    random_policy,
    stateful,
)
from t2f_lite.io import write_json
from t2f_lite.perception.model import CHECKPOINTS, load_model, model_policy
from t2f_lite.training.options import DEVICES, resolve_device


def make_policy(name: str, checkpoint: str | None = "benchmark", seed: int = 0, noise_px: float = 0.0,
                device: str = "cpu"):
    """The policy called `name` (oracle | random | model) and a line saying what it is; the model
    policy loads `checkpoint` (benchmark | full | a path) onto `device`; the oracle may get Gaussian
    pixel noise."""
    if noise_px and name != "oracle":
        raise ValueError(f"--noise-px applies to the oracle policy only, not to {name!r}")
    if name == "oracle":
        if noise_px:
            return (noisy_oracle_policy(noise_px, seed),
                    f"policy: the expert with Gaussian pixel noise, sigma {noise_px} px per coordinate")
        return stateful(oracle_policy), "policy: the expert (oracle)"
    if name == "random":
        return random_policy(seed), "policy: random pixels on the cloth"
    if name == "model":
        model = load_model(checkpoint).to(resolve_device(device))
        kind = model.meta.get("kind", "benchmark")
        note = ("trained without the unseen-task combinations and the unseen wording: SI / UI / UT are "
                "held-out figures" if kind == "benchmark" else
                "trained on every sub-task the planner writes, the unseen-task combinations included: its "
                "UT figure is not a held-out result (use --checkpoint benchmark for that)")
        return model_policy(model), f"checkpoint: {checkpoint} ({model.path}), {kind}: {note}"
    raise ValueError(f"unknown policy {name!r}; allowed: oracle, random, model")


def main(argv: list[str]) -> int:
    """`python -m t2f_lite evaluate`: see the module docstring."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite evaluate", description=first_paragraph(__doc__))
    ap.add_argument("--policy", default="model", choices=("oracle", "random", "model"))
    ap.add_argument("--episodes", type=int, default=10, help="episodes per task (or garment) and condition")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--checkpoint", default="benchmark",
                    help=f"the model policy's checkpoint: {' | '.join(CHECKPOINTS)} | PATH (default: benchmark)")
    ap.add_argument("--noise-px", type=float, default=0.0,
                    help="oracle only: Gaussian noise (sigma, px) on its pick and place pixels, to see how "
                         "many pixels of error a split forgives")
    ap.add_argument("--tasks", nargs="*", default=None, help="the rows of SI / UI / UT (default: all five)")
    ap.add_argument("--conditions", nargs="*", default=list(BENCHMARK_CONDITIONS),
                    help=f"of {' '.join(CONDITIONS)} (default: {' '.join(BENCHMARK_CONDITIONS)}; open: "
                         "held-out open plans, one row per garment)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--out", default=None, help="also write the table as JSON to this file")
    ap.add_argument("--device", default="cpu", choices=DEVICES, help="the model's device (default cpu)")
    a = ap.parse_args(argv)
    try:
        policy, what = make_policy(a.policy, a.checkpoint, a.seed, a.noise_px, a.device)
        print(what, file=sys.stderr)
        table = evaluate(policy, a.episodes, a.seed, tuple(a.conditions), a.tasks, progress=not a.json)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.out:
        write_json(a.out, table)
    print(json.dumps(table) if a.json else markdown(table))
    return 0

"""`python -m t2f_lite dagger`: the expert's labels on the model's own states (training/dagger.py)."""
from __future__ import annotations

import argparse

from t2f_lite.data.dataset import TRAIN_SPLITS
from t2f_lite.training.dagger import generate


def main(argv: list[str]) -> int:
    """`python -m t2f_lite dagger --checkpoint CKPT --out DIR --n N --seed S [--condition full|open|train]
    [--workers W]`: roll the perception checkpoint out on the condition's training episodes and record
    N states it reached, each labelled with the expert's pixels for the same sub-task, as a
    demonstration folder (`train --full --data EXPERT DIR` aggregates it; DAgger, Ross et al. 2011)."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite dagger", description=main.__doc__)
    ap.add_argument("--checkpoint", required=True, help="perception checkpoint that acts: full, benchmark or a path")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--n", type=int, required=True, help="number of records")
    ap.add_argument("--seed", type=int, default=0, help="seed of the episodes (default 0)")
    ap.add_argument("--condition", default="full", choices=TRAIN_SPLITS,
                    help="training episodes of full (default), open or train (unseen-task steps skipped)")
    ap.add_argument("--workers", type=int, default=2, help="processes making shards (default %(default)s)")
    a = ap.parse_args(argv)
    out = generate(a.checkpoint, a.out, a.n, a.seed, a.condition, a.workers)
    print(f"wrote {a.n} DAgger records ({a.condition}, checkpoint {a.checkpoint}) to {out}")
    return 0

"""`python -m t2f_lite ablate`: the miniature ablations of tables II and III (experiments/ablate.py):
every cell the quick recipe with one axis changed, evaluated on >= 10 episodes per task and
condition, each figure with its Wilson 95 % interval.

`python -m t2f_lite [--threads N] ablate [--episodes K] [--out FILE.md] [--data DIR] [--softmax-backbone PATH]
[--seed S] [--workdir DIR] [--cells CELL ...]`
"""
from __future__ import annotations

import argparse

import torch

from t2f_lite.commands.common import first_paragraph
from t2f_lite.cpu import default_threads
from t2f_lite.experiments.ablate import CELLS, MIN_EPISODES, ablate, check_cells, markdown
from t2f_lite.io import write_text
from t2f_lite.training.demos import ensure_demos, load_demos
from t2f_lite.training.options import check_run_options
from t2f_lite.training.train import QUICK_DEMOS


def main(argv: list[str]) -> int:
    """`python -m t2f_lite ablate`: see the module docstring."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite ablate", description=first_paragraph(__doc__))
    ap.add_argument("--episodes", type=int, default=MIN_EPISODES, help="episodes per task and condition (>= 10)")
    ap.add_argument("--out", default="runs/ablations.md", help="the markdown tables")
    ap.add_argument("--data", default=None, help=f"training demonstrations (default: the quick recipe's {QUICK_DEMOS})")
    ap.add_argument("--softmax-backbone", default=None, help="softmax-pretrained encoder (else made here)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workdir", default="runs/ablate", help="checkpoints and cached results")
    ap.add_argument("--cells", nargs="*", default=list(CELLS), help=f"of {' '.join(CELLS)}")
    a = ap.parse_args(argv)
    check_cells(a.cells, a.episodes)                        # before any data or training
    check_run_options(threads=default_threads(), seed=a.seed)
    demos = load_demos(ensure_demos(a.data, QUICK_DEMOS, a.seed))
    torch.set_num_threads(default_threads())
    results = ablate(demos, a.episodes, a.seed, a.workdir, a.cells, default_threads(), a.softmax_backbone)
    text = markdown(results, a.episodes, a.seed, len(demos["rgb"]))
    write_text(a.out, text)
    print(text)
    return 0

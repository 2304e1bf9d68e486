"""`python -m t2f_lite pretrain`: pretrain SigLIP-lite on simulator image-text pairs
(training/pretrain.py, the stand-in for SigLIP2's pretraining, paper section III-C).

The shipped checkpoints' frozen encoder was pretrained with the defaults for 595 steps on 16,000
training demonstrations (`python -m t2f_lite recipe benchmark --dry-run` lists the commands).
--out (default runs/siglip_lite.pt) is written every 50 steps and at the end; running the same
command again resumes from it.
"""
from __future__ import annotations

import argparse
import time

from t2f_lite.commands.common import first_paragraph
from t2f_lite.training.demos import load_folders
from t2f_lite.cpu import default_threads
from t2f_lite.training.pretrain import run
from t2f_lite.training.train import QUICK_DEMOS


def main(argv: list[str]) -> int:
    """`python -m t2f_lite pretrain`: pretrain SigLIP-lite (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite pretrain", description=first_paragraph(__doc__))
    ap.add_argument("--data", default=None, nargs="+",
                    help=f"training demonstrations folder(s), joined (default: {QUICK_DEMOS} generated into runs/)")
    ap.add_argument("--out", default="runs/siglip_lite.pt", help="the backbone file (resumed if it exists)")
    ap.add_argument("--steps", type=int, default=600, help="pretraining steps (default %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the batches")
    ap.add_argument("--loss", default="sigmoid", choices=("sigmoid", "softmax"),
                    help="SigLIP's sigmoid loss (default) or CLIP's softmax loss (table II's ablation)")
    ap.add_argument("--batch", type=int, default=32, help="image-caption pairs per step (default %(default)s)")
    ap.add_argument("--lr", type=float, default=1e-3, help="AdamW's learning rate (default %(default)s)")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    demos, roots = load_folders(a.data, QUICK_DEMOS, 0)
    print(f"loaded {len(demos['rgb'])} demonstrations from {', '.join(map(str, roots))} in "
          f"{time.perf_counter() - t0:.1f} s")
    ck = run(demos, a.out, a.steps, a.seed, a.loss, a.batch, a.lr, threads=default_threads())
    last = ck["history"][-1] if ck["history"] else [0, float("nan"), float("nan"), float("nan")]
    print(f"pretrained SigLIP-lite ({a.loss}) for {ck['step']} steps in {ck['elapsed_s']:.0f} s: "
          f"loss {last[1]:.4f} (global {last[2]:.4f}, dense {last[3]:.4f}) -> {a.out}")
    return 0

"""`python -m t2f_lite train`: train the perception module (training/train.py, paper section III-E).

`python -m t2f_lite train [--data DIR [DIR ...]] [--n N] [--minutes M] [--epochs E] [--steps S] [--seed S]
[--peft dora|lora|ia3|none|full] [--fusion cross|transformer] [--no-grounding] [--gate]
[--grounding-loss W] [--grounding-parts K] [--prior W] [--mirror-detail] [--occluders P]
[--augment P] [--full] [--backbone PATH|random] [--init CKPT] [--out PATH]`

- Data: --data folders of `python -m t2f_lite dataset` (joined), or one generated into
  runs/demos_train_<n>_<seed> when none is given.
- Checkpoint: --out (default runs/perception.pt), written every --save-every steps and at the end;
  the same command resumes it.
- Kind: the benchmark checkpoint by default (only demonstrations of the train split: no unseen-task
  combination, no unseen wording); --full trains the full checkpoint, which may read the full and
  open splits too (every sub-task the planner can write). The kind is in the checkpoint's meta.
- Fine-tuning: --init CKPT starts from a perception checkpoint instead of a backbone: its
  architecture (encoder, adapters, fusion, grounding maps, gate) and all its weights, with a fresh
  optimizer. The options that change no parameter's shape (--grounding-loss, --grounding-parts,
  --prior, --mirror-detail / --no-mirror-detail, --occluders, --augment) keep the checkpoint's values unless
  given on the command line (a changed one is printed); the checkpoint written records the init
  checkpoint's path, md5 and meta ("init").
"""
from __future__ import annotations

import argparse
import hashlib
import math
import time
from pathlib import Path

from t2f_lite.commands.common import first_paragraph
from t2f_lite.io import load_torch
from t2f_lite.perception.model import DEFAULT_CONFIG, LEGACY_DEFAULTS
from t2f_lite.perception.peft import trainable_parameters
from t2f_lite.training.demos import load_demos, load_folders
from t2f_lite.training.diagnostics import pixel_errors
from t2f_lite.training.options import check_run_options
from t2f_lite.training.pretrain import load_backbone
from t2f_lite.training.train import TUNE_KEYS, init_config, run


def tune_options(args: argparse.Namespace) -> dict:
    """The TUNE_KEYS options given on the command line (None = not given): a fresh run fills the
    rest from DEFAULT_CONFIG, a fine-tuning run (--init) from its checkpoint."""
    return {k: getattr(args, k) for k in TUNE_KEYS if getattr(args, k) is not None}


def parser() -> argparse.ArgumentParser:
    """The command line of `python -m t2f_lite train` (the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite train",
                                 description=first_paragraph(__doc__))
    ap.add_argument("--data", default=None, nargs="+",
                    help="training demonstrations folder(s) (one is made if none is given)")
    ap.add_argument("--n", type=int, default=4000, help="demonstrations to generate if --data is absent")
    ap.add_argument("--max-demos", type=int, default=None,
                    help="use only the first N demonstrations (of each folder)")
    ap.add_argument("--minutes", type=float, default=None)
    ap.add_argument("--epochs", type=float, default=None)
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--peft", default="dora", choices=("dora", "lora", "ia3", "none", "full"))
    ap.add_argument("--fusion", default="cross", choices=("cross", "transformer"))
    ap.add_argument("--no-grounding", action="store_true",
                    help="decoders without the backbone's grounding maps (grounding.py)")
    ap.add_argument("--gate", action="store_true",
                    help="multiply the fused tokens by the grounding map before the decoders")
    keep = " (default: %s; with --init: the checkpoint's)"
    ap.add_argument("--grounding-loss", type=float, default=None,
                    help="weight of the loss that keeps the grounding maps on the pick / place pixels"
                    + keep % DEFAULT_CONFIG["grounding_loss"])
    ap.add_argument("--grounding-parts", type=int, default=None,
                    help="other keypoints per image whose part captions the grounding loss also scores"
                    + keep % DEFAULT_CONFIG["grounding_parts"])
    ap.add_argument("--prior", type=float, default=None,
                    help="weight of log G added to the decoders' logits (model.grounding_prior; 0 = off)"
                    + keep % DEFAULT_CONFIG["prior"])
    ap.add_argument("--mirror-detail", action=argparse.BooleanOptionalAction, default=None,
                    help="left-right symmetric kernels in the decoders' detail stem (decoder.py)"
                    + keep % ("on" if DEFAULT_CONFIG["mirror_detail"] else "off"))
    ap.add_argument("--occluders", type=float, default=None,
                    help="probability of a random flap over a training image (occluders.py)"
                    + keep % DEFAULT_CONFIG["occluders"])
    ap.add_argument("--augment", type=float, default=None,
                    help="probability of a random rotation (up to 5 deg) and shift (up to 5 px) of a training "
                         "image, labels moved with it (augment.py)" + keep % DEFAULT_CONFIG["augment"])
    ap.add_argument("--full", action="store_true",
                    help="train the full checkpoint: the full and open splits are allowed (default: the "
                         "benchmark kind, train split only)")
    ap.add_argument("--backbone", default="runs/siglip_lite.pt", help="pretrained SigLIP-lite or 'random'")
    ap.add_argument("--init", default=None,
                    help="fine-tune this perception checkpoint (its architecture and weights; --backbone unused)")
    ap.add_argument("--out", default="runs/perception.pt")
    ap.add_argument("--save-every", type=int, default=200)
    ap.add_argument("--eval-data", default=None, help="demonstrations to report pixel errors on")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (1 is faster on a busy machine)")
    return ap


def main(argv: list[str]) -> int:
    """`python -m t2f_lite train`: see the module docstring."""
    ap = parser()
    a = ap.parse_args(argv)
    if Path(a.out).is_dir():
        print(f"error: --out {a.out} is a folder; give the checkpoint's file name, "
              f"e.g. {Path(a.out) / 'perception.pt'}")
        return 2
    check_run_options(steps=a.steps, minutes=a.minutes, batch=a.batch, lr=a.lr, save_every=a.save_every,
                      threads=a.threads, seed=a.seed)
    # the model's sources first (a missing or damaged file stops before the demonstrations load)
    tune = tune_options(a)
    config = {"peft": a.peft, "fusion": a.fusion, "grounding": not a.no_grounding, "gate": a.gate,
              **{k: DEFAULT_CONFIG[k] for k in TUNE_KEYS}, **tune}
    init, meta = None, {"command": "python -m t2f_lite train " + " ".join(argv)}
    if a.init is not None:
        if not Path(a.init).is_file():
            print(f"error: no checkpoint at {a.init} to fine-tune")
            return 2
        ck = load_torch(a.init)
        given = {k: config[k] for k, flag in (("peft", "peft"), ("fusion", "fusion"),
                                               ("grounding", "no_grounding"), ("gate", "gate"))
                 if getattr(a, flag) != ap.get_default(flag)}         # architecture flags on the command line
        config = init_config(ck, {**given, **tune}, a.init)
        before = {**LEGACY_DEFAULTS, **ck["config"]}
        changed = [f"{k} {before.get(k)!r} -> {config[k]!r}" for k in TUNE_KEYS if before.get(k) != config[k]]
        print(f"fine-tuning {a.init}" + (f"; changed options: {', '.join(changed)}" if changed else ""))
        init, backbone = ck["state_dict"], None
        meta["init"] = {"path": a.init, "md5": hashlib.md5(Path(a.init).read_bytes()).hexdigest(),
                        "meta": ck.get("meta", {})}
    elif a.backbone == "random":
        backbone = None
    else:
        if not Path(a.backbone).is_file():
            print(f"error: no backbone at {a.backbone}: run `python -m t2f_lite pretrain --out "
                  f"{a.backbone}` first, or pass --backbone random")
            return 2
        enc_cfg, backbone = load_backbone(a.backbone)
        config["encoder"] = enc_cfg
    meta["backbone"] = a.backbone if a.init is None else None
    t_start = time.perf_counter()
    demos, roots = load_folders(a.data, a.n, a.seed, a.max_demos)
    print(f"loaded {len(demos['rgb'])} demonstrations from {', '.join(map(str, roots))} in "
          f"{time.perf_counter() - t_start:.1f} s")
    meta["data"] = str(roots[0]) if len(roots) == 1 else [str(r) for r in roots]
    steps = a.steps
    if a.epochs is not None:
        steps = int(math.ceil(a.epochs * len(demos["rgb"]) / a.batch))
    if steps is None and a.minutes is None:
        a.minutes = 10.0
    model = run(demos, a.out, config, backbone, steps, a.minutes, a.seed, a.batch, a.lr,
                a.save_every, threads=a.threads, meta=meta, init=init, kind="full" if a.full else "benchmark")
    t, n = trainable_parameters(model)
    print(f"trained {model.meta['steps']} steps in {model.meta['elapsed_s']:.0f} s; trainable "
          f"{t} / {n} parameters ({100 * t / n:.2f} %) -> {a.out}")
    if a.eval_data:
        print("pixel errors:", pixel_errors(model, load_demos(a.eval_data)))
    return 0

"""`python -m t2f_lite train`: train the perception module (training/train.py, paper section III-E).

With no option it is the quick recipe's train step (`python -m t2f_lite recipe quick` is the whole
recipe): the shipped architecture (model.DEFAULT_CONFIG: DoRA on the frozen SigLIP-lite,
cross-attention fusion, the CUN decoders with grounding maps, the grounding prior 4, the mirror-blind
detail stem) from the shipped frozen encoder, trained as train.TRAIN_DEFAULTS says (1,300 steps at a
peak learning rate of 2e-3, the part grounding loss on 3 keypoints per image) on the quick recipe's
data.

- Data: --data folders of `python -m t2f_lite dataset` (joined without a copy: training/demos.py),
  or one generated into runs/demos_train_<n>_0 when none is given.
- Start: --init takes a SigLIP-lite backbone (`pretrain`'s output: fresh adapters, fusion and
  decoders on it) or a perception checkpoint (benchmark, full or a path: its architecture and all
  its weights are fine-tuned, with a fresh optimizer); without it, the shipped frozen encoder
  (model.frozen_backbone) with fresh adapters, fusion and decoders. The checkpoint written records
  the init file's path, md5 and meta ("init").
- Configuration: --set KEY=VALUE changes a key of the model's configuration (model.DEFAULT_CONFIG,
  e.g. `--set prior=0 mirror_detail=false`, `--set peft=lora`) or the training setting
  grounding_parts (train.TRAIN_DEFAULTS; --steps, --lr, --seed, --full and --device are the others).
  A fine-tuning run keeps the init checkpoint's architecture; the keys that change no parameter's
  shape (train.TUNE_KEYS: the prior, the mirror-blind stem) take their defaults unless set, as in
  any run, and the changes from the init checkpoint are printed.
- Kind: the benchmark kind by default (only demonstrations of the train split: no unseen-task
  combination, no unseen wording); --full trains the full kind, which may read the full and open
  splits too. The kind is in the checkpoint's meta.
- Checkpoint: --out, written every 200 steps and at the end; the same command resumes it. The run
  prints its peak resident memory.
Threads: `python -m t2f_lite --threads N train ...` (default: the cores this process may use, at
most 2; cpu.py).
"""
from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

import torch

from t2f_lite.commands.common import first_paragraph
from t2f_lite.io import load_torch
from t2f_lite.perception.model import CHECKPOINTS, DEFAULT_CONFIG, FORMAT, checkpoint_path, frozen_backbone
from t2f_lite.perception.peft import trainable_parameters
from t2f_lite.training import pretrain
from t2f_lite.training.demos import load_folders
from t2f_lite.cpu import default_threads
from t2f_lite.training.options import DEVICES, check_run_options, peak_rss_mb
from t2f_lite.training.train import QUICK_DEMOS, TRAIN_DEFAULTS, TUNE_KEYS, check_train_config, init_config, run


def parser() -> argparse.ArgumentParser:
    """The command line of `python -m t2f_lite train` (the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite train", description=first_paragraph(__doc__))
    ap.add_argument("--data", default=None, nargs="+",
                    help=f"training demonstrations folder(s), joined (default: {QUICK_DEMOS} generated into "
                         "runs/)")
    ap.add_argument("--init", default=None,
                    help="start from a pretrained SigLIP-lite file (fresh adapters and decoders) or a perception "
                         "checkpoint to fine-tune (benchmark, full or a path); default: the shipped frozen encoder")
    ap.add_argument("--steps", type=int, default=TRAIN_DEFAULTS["steps"],
                    help="training steps of batch 16 (default %(default)s)")
    ap.add_argument("--lr", type=float, default=TRAIN_DEFAULTS["lr"], help="Adam's peak learning rate (default %(default)s)")
    ap.add_argument("--seed", type=int, default=TRAIN_DEFAULTS["seed"], help="seed of the initialisation and the batches")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                    help="change the model's configuration (model.DEFAULT_CONFIG) or grounding_parts, e.g. prior=0 "
                         "grounding_parts=0 mirror_detail=false (with --init only keys that change no parameter's "
                         "shape: " + ", ".join(TUNE_KEYS) + ")")
    ap.add_argument("--full", action="store_true",
                    help="train the full kind: the full and open splits are allowed (default: the benchmark "
                         "kind, train split only)")
    ap.add_argument("--out", default="runs/perception.pt", help="the checkpoint (resumed if it exists)")
    ap.add_argument("--device", default="cpu", choices=DEVICES,
                    help="cpu (default), cuda, or auto: cuda when available")
    return ap


SETTABLE_TRAINING = ("grounding_parts",)      # training settings --set takes (the others have flags)


def parse_settings(items: list[str]) -> dict:
    """`--set KEY=VALUE ...` -> {key: value}: keys of model.DEFAULT_CONFIG but "encoder", or
    SETTABLE_TRAINING; each value parsed as the default's type (true / false for flags). A
    ValueError names what was wrong and what is allowed."""
    defaults = {**{k: v for k, v in DEFAULT_CONFIG.items() if k != "encoder"},
                **{k: TRAIN_DEFAULTS[k] for k in SETTABLE_TRAINING}}
    out: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in defaults:
            raise ValueError(f"--set {item!r}: give KEY=VALUE with KEY one of {', '.join(defaults)}")
        default = defaults[key]
        try:
            if isinstance(default, bool):
                if text.lower() not in ("true", "false", "1", "0", "on", "off"):
                    raise ValueError
                value = text.lower() in ("true", "1", "on")
            else:
                value = type(default)(text)
        except ValueError:
            raise ValueError(f"--set {item!r}: {key} takes a {type(default).__name__} "
                             f"(default {default!r})") from None
        out[key] = value
    return out


def start_from(init: str | None, config: dict, meta: dict, given: tuple = ()) -> tuple[dict, dict | None, dict | None]:
    """(config, backbone, init weights) of a run's --init (the module docstring); records the
    start in meta. `given`: the keys set on the command line (an architecture key among them must
    match a fine-tuned checkpoint's). A missing or unreadable file raises FileNotFoundError /
    ValueError."""
    if init is None:
        meta["backbone"] = "shipped frozen SigLIP-lite (model.frozen_backbone)"
        enc_cfg, backbone = frozen_backbone()
        return {**config, "encoder": enc_cfg}, backbone, None
    path = checkpoint_path(init) if init in CHECKPOINTS else Path(init)
    if not path.is_file():
        raise FileNotFoundError(f"--init {init}: no such file (give pretrain's output, a perception checkpoint, "
                                f"or one of {', '.join(CHECKPOINTS)})")
    ck = load_torch(path)
    if isinstance(ck, dict) and ck.get("format") == pretrain.FORMAT:
        meta["backbone"] = str(init)
        enc_cfg, backbone = pretrain.load_backbone(path)
        return {**config, "encoder": enc_cfg}, backbone, None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise ValueError(f"--init {init} is neither a SigLIP-lite backbone ({pretrain.FORMAT}) nor a perception "
                         f"checkpoint ({FORMAT})")
    new = init_config(ck, {k: v for k, v in config.items() if k in TUNE_KEYS or k in given}, str(init))
    changed = [f"{k} {ck['config'].get(k)!r} -> {new[k]!r}" for k in TUNE_KEYS if ck["config"].get(k) != new[k]]
    print(f"fine-tuning {init}" + (f"; changed options: {', '.join(changed)}" if changed else ""))
    meta["init"] = {"path": str(init), "md5": hashlib.md5(path.read_bytes()).hexdigest(), "meta": ck.get("meta", {})}
    return new, None, ck["state_dict"]


def main(argv: list[str]) -> int:
    """`python -m t2f_lite train`: see the module docstring."""
    a = parser().parse_args(argv)
    if Path(a.out).is_dir():
        print(f"error: --out {a.out} is a folder; give the checkpoint's file name, "
              f"e.g. {Path(a.out) / 'perception.pt'}")
        return 2
    threads = default_threads()
    check_run_options(threads=threads)
    settings = parse_settings(a.set)
    training = {"steps": a.steps, "lr": a.lr, "seed": a.seed, "kind": "full" if a.full else "benchmark",
                "device": a.device, **{k: v for k, v in settings.items() if k in SETTABLE_TRAINING}}
    check_train_config(training)                               # a clear error before any work
    model_settings = {k: v for k, v in settings.items() if k not in SETTABLE_TRAINING}
    config = {**{k: v for k, v in DEFAULT_CONFIG.items() if k != "encoder"}, **model_settings}
    meta = {"command": "python -m t2f_lite train " + " ".join(argv)}
    config, backbone, init = start_from(a.init, config, meta, tuple(model_settings))   # before the data load
    t_start = time.perf_counter()
    demos, roots = load_folders(a.data, QUICK_DEMOS, 0)
    print(f"loaded {len(demos['rgb'])} demonstrations from {', '.join(map(str, roots))} in "
          f"{time.perf_counter() - t_start:.1f} s")
    check_train_config(training, demos)
    meta["data"] = [Path(r).name for r in roots]
    torch.set_num_threads(threads)
    model = run(demos, a.out, training, config, backbone, init, meta)
    t, n = trainable_parameters(model)
    print(f"trained {model.meta['steps']} steps in {model.meta['elapsed_s']:.0f} s; trainable "
          f"{t} / {n} parameters ({100 * t / n:.2f} %) -> {a.out}")
    curve = model.meta["curve"]
    if curve["heldout"]:
        print(f"held-out loss {curve['heldout'][-1][1]:.5f} ({model.meta['n_heldout']} demonstrations; eq. 14 + "
              f"the grounding terms); eq. 14's floor {curve['floor']:.5f}")
    print(f"peak resident memory: {peak_rss_mb():.0f} MB")
    return 0

"""`python -m t2f_lite train`: train the perception module (training/train.py, paper section III-E).

With no option it trains the shipped architecture (model.DEFAULT_CONFIG: DoRA on the frozen
SigLIP-lite, cross-attention fusion, the CUN decoders with grounding maps, the grounding prior 4,
the part grounding loss 3, the mirror-blind detail stem) from the shipped frozen encoder, on the
quick recipe's data and budget (`python -m t2f_lite recipe quick` is the whole recipe).

- Data: --data folders of `python -m t2f_lite dataset` (joined without a copy: training/demos.py),
  or one generated into runs/demos_train_<n>_0 when none is given.
- Start: --init takes a SigLIP-lite backbone (`pretrain`'s output: fresh adapters, fusion and
  decoders on it) or a perception checkpoint (benchmark, full or a path: its architecture and all
  its weights are fine-tuned, with a fresh optimizer); without it, the shipped frozen encoder
  (model.frozen_backbone) with fresh adapters, fusion and decoders. The checkpoint written records
  the init file's path, md5 and meta ("init").
- Configuration: model.DEFAULT_CONFIG, changed by --set KEY=VALUE (e.g. `--set prior=0
  mirror_detail=false`, `--set peft=lora`). A fine-tuning run keeps the init checkpoint's
  architecture; the keys that change no parameter's shape (train.TUNE_KEYS: the losses, the prior,
  the mirror-blind stem, relabelled queries) take their defaults unless set, as in any run, and
  the changes from the init checkpoint are printed.
- Kind: the benchmark kind by default (only demonstrations of the train split: no unseen-task
  combination, no unseen wording); --full trains the full kind, which may read the full and open
  splits too. The kind is in the checkpoint's meta.
- Checkpoint: --out, written every 200 steps and at the end; the same command resumes it. The run
  prints its peak resident memory.
Threads: `python -m t2f_lite --threads N train ...` (default 2; 1 is faster when another job
shares the machine).
"""
from __future__ import annotations

import argparse
import hashlib
import time
from pathlib import Path

from t2f_lite.commands.common import first_paragraph
from t2f_lite.io import load_torch
from t2f_lite.perception.model import CHECKPOINTS, DEFAULT_CONFIG, FORMAT, checkpoint_path, frozen_backbone
from t2f_lite.perception.peft import trainable_parameters
from t2f_lite.training import pretrain
from t2f_lite.training.demos import load_folders
from t2f_lite.cpu import default_threads
from t2f_lite.training.options import DEVICES, check_run_options, peak_rss_mb, resolve_device
from t2f_lite.training.train import QUICK_DEMOS, QUICK_STEPS, TUNE_KEYS, init_config, run


def parser() -> argparse.ArgumentParser:
    """The command line of `python -m t2f_lite train` (the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite train", description=first_paragraph(__doc__))
    ap.add_argument("--data", default=None, nargs="+",
                    help=f"training demonstrations folder(s), joined (default: {QUICK_DEMOS} generated into "
                         "runs/)")
    ap.add_argument("--init", default=None,
                    help="start from a pretrained SigLIP-lite file (fresh adapters and decoders) or a perception "
                         "checkpoint to fine-tune (benchmark, full or a path); default: the shipped frozen encoder")
    ap.add_argument("--steps", type=int, default=QUICK_STEPS, help="training steps of batch 16 (default %(default)s)")
    ap.add_argument("--lr", type=float, default=1e-3, help="Adam's peak learning rate (default %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the batches")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE",
                    help="change the model's configuration (model.DEFAULT_CONFIG), e.g. prior=0 grounding_parts=0 "
                         "mirror_detail=false relabel=0.5 (with --init only keys that change no parameter's shape: "
                         + ", ".join(TUNE_KEYS) + ")")
    ap.add_argument("--full", action="store_true",
                    help="train the full kind: the full and open splits are allowed (default: the benchmark "
                         "kind, train split only)")
    ap.add_argument("--out", default="runs/perception.pt", help="the checkpoint (resumed if it exists)")
    ap.add_argument("--device", default="cpu", choices=DEVICES,
                    help="cpu (default), cuda, or auto: cuda when available")
    return ap


def parse_settings(items: list[str]) -> dict:
    """`--set KEY=VALUE ...` -> {key: value}: keys of model.DEFAULT_CONFIG but "encoder", each value
    parsed as the default's type (true / false for flags). A ValueError names what was wrong and
    what is allowed."""
    keys = [k for k in DEFAULT_CONFIG if k != "encoder"]
    out: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in keys:
            raise ValueError(f"--set {item!r}: give KEY=VALUE with KEY one of {', '.join(keys)}")
        default = DEFAULT_CONFIG[key]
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
    check_run_options(steps=a.steps, lr=a.lr, threads=default_threads(), seed=a.seed)
    resolve_device(a.device)                                   # a clear error before any work
    settings = parse_settings(a.set)
    config = {**{k: v for k, v in DEFAULT_CONFIG.items() if k != "encoder"}, **settings}
    meta = {"command": "python -m t2f_lite train " + " ".join(argv)}
    config, backbone, init = start_from(a.init, config, meta, tuple(settings))   # before the data load
    t_start = time.perf_counter()
    demos, roots = load_folders(a.data, QUICK_DEMOS, 0)
    print(f"loaded {len(demos['rgb'])} demonstrations from {', '.join(map(str, roots))} in "
          f"{time.perf_counter() - t_start:.1f} s")
    meta["data"] = [Path(r).name for r in roots]
    model = run(demos, a.out, config, backbone, a.steps, a.seed, lr=a.lr, threads=default_threads(), meta=meta,
                init=init, kind="full" if a.full else "benchmark", device=a.device)
    t, n = trainable_parameters(model)
    print(f"trained {model.meta['steps']} steps in {model.meta['elapsed_s']:.0f} s; trainable "
          f"{t} / {n} parameters ({100 * t / n:.2f} %) -> {a.out}")
    print(f"peak resident memory: {peak_rss_mb():.0f} MB")
    return 0

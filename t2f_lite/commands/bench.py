"""`python -m t2f_lite bench NAME [options]`: run a benchmark of t2f_lite/bench/ and print its
measured figures as one JSON line.

    bench sim | dataset | robot  [--fast]
    bench train   [--fast] [--busy N]   (N busy processes beside: idle and busy ms per step, their ratio)
    bench model   [--fast] [--device cpu|cuda|auto]
    bench demo    [--fast] [--seeds A-B | S,S,...] [--checkpoint full|benchmark|PATH]
    bench pixels  [--fast] [--checkpoint benchmark|full|PATH] [--n N] [--seed S] [--split test|open]
    bench asr     [--fast] [--split held|tune] [--tune] [--models M,M] [--voices V,V,...] [--n N] [--threads T]

The bench module is imported when its name is given (importlib), so one bench does not pay for
another's imports.
"""
from __future__ import annotations

import argparse
import importlib
import json
import sys

from t2f_lite.commands.common import first_paragraph

BENCHES = ("sim", "dataset", "model", "robot", "demo", "pixels", "asr", "train")
MAX_SEEDS = 1000    # 5 commands x 1000 seeds is about three hours on this machine


def parse_seeds(text: str) -> tuple[int, ...]:
    """"A-B" (inclusive) or "S,S,..." -> the seeds; anything else is a ValueError saying what is allowed."""
    try:
        if "-" in text:
            a, b = (int(v) for v in text.split("-"))
            seeds = range(a, b + 1)                 # a range: its length is known without listing it
        else:
            seeds = [int(v) for v in text.split(",")]
    except ValueError:
        seeds = []
    if not 0 < len(seeds) <= MAX_SEEDS or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds must be a range A-B with 0 <= A <= B or distinct seeds S,S,... >= 0, "
                         f"at most {MAX_SEEDS} of them, got {text!r}")
    return tuple(seeds)


def _parser(name: str, doc: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=f"python -m t2f_lite bench {name}", description=first_paragraph(doc))
    ap.add_argument("--fast", action="store_true", help="a smaller, quicker run")
    return ap


def bench_options(name: str, doc: str, argv: list[str]) -> dict:
    """The keyword arguments of bench NAME's run() from its command line."""
    ap = _parser(name, doc)
    if name == "demo":
        ap.add_argument("--seeds", default=None, help="A-B (inclusive) or S,S,... (default 0-9; --fast: 0-1)")
        ap.add_argument("--checkpoint", default=None, help="full | benchmark | PATH (default: full)")
    elif name == "model":
        ap.add_argument("--device", default="cpu", choices=("auto", "cpu", "cuda"),
                        help="where the models run (default cpu; one CPU thread either way)")
    elif name == "pixels":
        ap.add_argument("--checkpoint", default="benchmark", help="benchmark | full | PATH (default: benchmark)")
        ap.add_argument("--n", type=int, default=200, help="test demonstrations per condition (--fast: 20)")
        ap.add_argument("--seed", type=int, default=7, help="test demonstrations' seed (--split open: the "
                        "evaluation seed, as evaluate --seed; give 0 for evaluate's default)")
        ap.add_argument("--split", default="test", choices=("test", "open"),
                        help="test: SI and UT test demonstrations; open: the open split's episodes, the "
                             "expert's pixels on the model's own state")
    elif name == "train":
        ap.add_argument("--busy", type=int, default=0,
                        help="also measure with N single-threaded busy processes beside (default 0: idle only)")
    elif name == "asr":
        ap.add_argument("--split", default="held", choices=("held", "tune"),
                        help="held: the held-out voices and commands (default); tune: those the constants were set on")
        ap.add_argument("--tune", dest="tune_constants", action="store_true",
                        help="search the recogniser's two constants on the tune split and print them")
        ap.add_argument("--models", default=None, help="recognisers M,M of system/asr.py MODELS (default: installed)")
        ap.add_argument("--misses", action="store_true", help="list the utterances not run right")
        ap.add_argument("--save", default=None, help="write every utterance's transcripts to this JSON file")
        ap.add_argument("--voices", default=None, help="espeak-ng voices V,V,... (default: the split's; --fast: two)")
        ap.add_argument("--n", type=int, default=None, help="commands per list, known and open (default all; "
                        "--fast: 3)")
        ap.add_argument("--threads", type=int, default=1, help="recogniser CPU threads (default 1: one core)")
    kwargs = vars(ap.parse_args(argv))
    if name == "demo" and kwargs["seeds"] is not None:
        kwargs["seeds"] = parse_seeds(kwargs["seeds"])
    return kwargs


def main(argv: list[str]) -> int:
    """`bench NAME [options]`: run t2f_lite.bench.NAME.run() and print its figures as one JSON line."""
    if not argv or argv[0] not in BENCHES:
        print(f"usage: python -m t2f_lite bench {{{'|'.join(BENCHES)}}} [--fast] [--help]", file=sys.stderr)
        return 2
    module = importlib.import_module(f"t2f_lite.bench.{argv[0]}")
    figures = module.run(**bench_options(argv[0], module.__doc__, argv[1:]))
    print(json.dumps(figures))
    return 0

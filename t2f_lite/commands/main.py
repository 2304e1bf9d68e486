"""The command line: `python -m t2f_lite <command> ...`.

Each command is a module of t2f_lite.commands whose `main(argv)` parses its own arguments (so
`python -m t2f_lite <command> --help` shows them) and calls the library; the module is imported by
name when its command is given (importlib), so a command pays only for the components it needs.
Bad input (a ValueError or FileNotFoundError from a command) and a path that cannot be read or
written (an OSError) print "error: <message>" and exit with status 2; T2F_LITE_TRACEBACK=1 shows
the traceback instead.

`python -m t2f_lite --threads N <command> ...` sets the torch threads of the training commands
(train, pretrain, ablate; environment variable T2F_THREADS, default 2): 1 is faster when another
job shares a 2-core machine.
"""
from __future__ import annotations

import importlib
import os
import sys

# command -> (module in t2f_lite.commands, one-line help)
COMMANDS = {
    "demo": ("demo", "the whole system: speech or text command -> plan -> perception -> UR5 -> folded cloth"),
    "fold": ("fold", "run one named fold on a garment and write before/after images and metrics"),
    "dataset": ("dataset", "generate expert demonstrations (npz shards + JSON index)"),
    "dagger": ("dagger", "label the model's own states with the expert's pixels (DAgger; a demonstration folder)"),
    "evaluate": ("evaluate", "score a policy (oracle | random | model) with the benchmark protocol"),
    "pretrain": ("pretrain", "pretrain SigLIP-lite on simulator image-text pairs"),
    "train": ("train", "train the perception module (DoRA + fusion + decoders)"),
    "recipe": ("recipe", "make a checkpoint from nothing: recipe quick | benchmark | full [--dry-run]"),
    "ablate": ("ablate", "run the miniature ablations (tables II and III)"),
    "plan": ("plan", "decompose a high-level command into sub-tasks (--list: known commands)"),
    "eval-planner": ("eval_planner", "planning success per task, every plan verified in simulation"),
    "grade": ("grade", "grade an exercise: python -m t2f_lite grade exercises/ex01_fold_metrics"),
    "render-notebooks": ("render_notebooks", "execute the notebooks in full mode into docs/notebooks/ (--only NAME ...)"),
    "bench": ("bench", "benchmarks: bench sim | dataset | model | robot | demo | pixels | asr | train (one JSON line)"),
}


def usage() -> str:
    """The command list of `python -m t2f_lite --help`."""
    lines = ["usage: python -m t2f_lite [--threads N] <command> [args]", "", "commands:"]
    width = max(map(len, COMMANDS)) + 1
    lines += [f"  {name:<{width}} {text}" for name, (_, text) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch `python -m t2f_lite <command> ...` to t2f_lite.commands.<module>.main(argv)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--threads"]:
        if len(argv) < 2 or not argv[1].isdigit() or int(argv[1]) < 1:
            print("error: --threads takes an integer >= 1, before the command "
                  "(python -m t2f_lite --threads 1 train ...)", file=sys.stderr)
            return 2
        os.environ["T2F_THREADS"] = argv[1]
        argv = argv[2:]
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(f"t2f_lite.commands.{COMMANDS[name][0]}")
        return int(module.main(rest) or 0)
    except SystemExit as exc:       # argparse's usage errors (2) and --help (0), as a return code
        return exc.code if isinstance(exc.code, int) else 2
    except (ValueError, FileNotFoundError) as exc:   # bad input: the message says what and what is allowed
        if os.environ.get("T2F_LITE_TRACEBACK"):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:          # a path that cannot be read or written (a file where a folder goes, ...)
        if os.environ.get("T2F_LITE_TRACEBACK"):
            raise
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(f"error: cannot read or write{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2

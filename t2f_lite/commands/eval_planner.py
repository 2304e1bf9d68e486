"""`python -m t2f_lite eval-planner`: planning success per task (table IV in miniature), every plan
verified in simulation (experiments/planner_eval.py)."""
from __future__ import annotations

import argparse
import json
import sys

from t2f_lite.commands.common import add_backend_arguments, backend_from_args
from t2f_lite.experiments.planner_eval import evaluate_planner, markdown, read_commands
from t2f_lite.planning.llm import LLMError


def main(argv: list[str]) -> int:
    """`python -m t2f_lite eval-planner [--backend rule|http] [--commands FILE] [--seeds S ...] [--json]`."""
    parser = argparse.ArgumentParser(prog="python -m t2f_lite eval-planner",
                                     description="Planning success per task (table IV), every plan "
                                                 "verified in simulation.")
    parser.add_argument("--commands", default=None, help='JSON lines {"command": ..., "task": "DSF"} '
                                                         "(default: the project's seen and unseen phrasings, "
                                                         "its open commands and its everyday commands)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="initial poses to verify on")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_backend_arguments(parser)
    args = parser.parse_args(argv)
    try:
        commands = read_commands(args.commands) if args.commands else None
        result = evaluate_planner(backend_from_args(args), commands, seeds=args.seeds)
    except (ValueError, LLMError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result) if args.json else markdown(result))
    return 0

"""`python -m t2f_lite plan "COMMAND"`: the task planner alone (paper section III-B)."""
from __future__ import annotations

import argparse
import json
import sys

from t2f_lite.commands.common import add_backend_arguments, backend_from_args
from t2f_lite.data import language
from t2f_lite.planning.llm import LLMError
from t2f_lite.planning.planner import PlanError, plan


def main(argv: list[str]) -> int:
    """`python -m t2f_lite plan "COMMAND" [--backend rule|http] [--json]` | `plan --list`.

    Prints the choices the planner made where the command left them open ("Note: folding from left
    to right", Plan.notes), then the numbered sub-tasks; or one JSON object {"command", "plan",
    "notes"}; exit code 2 when no valid plan comes back.
    """
    parser = argparse.ArgumentParser(prog="python -m t2f_lite plan",
                                     description="Decompose a high-level command into sub-tasks (section III-B).")
    parser.add_argument("command", nargs="?", help='e.g. "Fold the T-shirt in thirds"')
    parser.add_argument("--list", action="store_true", help="print the known commands as TASK<TAB>command")
    parser.add_argument("--scene", default=None, help="the scene text (default: from the command's garment)")
    parser.add_argument("--json", action="store_true", help='print {"command": ..., "plan": [...], "notes": [...]}')
    add_backend_arguments(parser)
    args = parser.parse_args(argv)
    if args.list:
        for task, command in language.commands("all"):
            print(f"{task}\t{command}")
        return 0
    if not args.command:
        parser.print_usage(sys.stderr)
        print("error: give a command, e.g. \"Fold the T-shirt in thirds\", or --list", file=sys.stderr)
        return 2
    try:
        subtasks = plan(args.command, scene=args.scene, backend=backend_from_args(args))
    except PlanError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (LLMError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"command": args.command, "plan": list(subtasks), "notes": subtasks.notes}))
    else:
        for note in subtasks.notes:
            print(f"Note: {note}")
        for i, s in enumerate(subtasks, 1):
            print(f"{i}. {s}")
    return 0

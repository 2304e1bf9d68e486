"""`python -m t2f_lite grade EXERCISE`: grade a student's exercise file (t2f_lite/grading.py)."""
from __future__ import annotations

import argparse
import json
import sys

from t2f_lite.grading import grade, report


def main(argv: list[str]) -> int:
    """`python -m t2f_lite grade EXERCISE [--student FILE] [--json] [--timeout S]`.

    EXERCISE is the student's exercise folder (or the exercise's name); its name picks the library's
    own checks, and a changed checks.py in the folder is ignored with a note in the report. Exit
    code 0 whatever the score (an autograder reads the score), 2 when the exercise is invalid.
    """
    parser = argparse.ArgumentParser(prog="python -m t2f_lite grade",
                                     description="Grade a student's exercise file against the library's checks.")
    parser.add_argument("exercise_dir", metavar="EXERCISE",
                        help="an exercise folder, e.g. exercises/ex01_fold_metrics, or an exercise's name")
    parser.add_argument("--student", default=None, help="the student's file (default: EXERCISE/student.py)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds allowed per check (default 10)")
    args = parser.parse_args(argv)
    try:
        result = grade(args.exercise_dir, args.student, timeout_s=args.timeout)
    except (FileNotFoundError, ValueError, ImportError, SyntaxError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result) if args.json else report(result))
    return 0

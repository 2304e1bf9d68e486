"""The graded-exercise harness shared by every exercise in exercises/.

An exercise is a folder `exercises/exNN_topic/` holding the task text (README.md), the student's stub
(student.py) and the checks (checks.py, a list `CHECKS` of `Check`s worth points). A check receives the
imported student module and raises AssertionError with a message when the student's answer is wrong;
the reference answer is always the library's own function, on seeded inputs.

Each check runs in its own child process with a timeout, so a student function that raises, returns
garbage, prints a flood of text or loops forever costs that check's points and never crashes or hangs
the grader. A student file that does not import scores 0, with the import error in the report.

    python -m t2f_lite grade exercises/ex01_fold_metrics                 # the score table
    python -m t2f_lite grade exercises/ex01_fold_metrics --json          # one JSON object
    python -m t2f_lite grade exercises/ex01_fold_metrics --student my.py --timeout 5
"""
from __future__ import annotations

import argparse
import importlib.util
import itertools
import json
import math
import multiprocessing as mp
import os
import sys
import textwrap
import traceback
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

MAX_MESSAGE_CHARS = 400  # a check's message is cut here, so a flood of text cannot bury the table


@dataclass
class Check:
    """One graded check: `fn(student_module)` passes by returning, fails by raising."""

    name: str
    points: float
    fn: Callable[[types.ModuleType], None]


_counter = itertools.count()


def load_module(path: str | os.PathLike) -> types.ModuleType:
    """Import the Python file at `path` under a fresh, unique module name and return the module."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such Python file: {path}")
    name = f"_t2f_graded_{path.stem}_{os.getpid()}_{next(_counter)}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot import {path}: not a Python source file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses and pickling look the module up by name while it runs
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


# --------------------------------------------------------------------------------------------------
# helpers for check authors


def assert_close(actual: Any, expected: Any, atol: float = 1e-8, rtol: float = 1e-6,
                 what: str = "the result") -> None:
    """Assert that `actual` equals `expected` (a number or an array) within atol + rtol * |expected|.

    Fails with a message a student can act on: None (a missing `return`), the wrong type, the wrong
    shape, NaN or infinite values, or the largest error and where it is.
    """
    if actual is None:
        raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
    exp = np.asarray(expected, dtype=np.float64)
    try:
        act = np.asarray(actual, dtype=np.float64)
    except (TypeError, ValueError):
        kind = "a number" if exp.ndim == 0 else f"an array of shape {exp.shape}"
        raise AssertionError(f"{what} should be {kind}, got {type(actual).__name__}: "
                             f"{_short(repr(actual))}") from None
    if act.shape != exp.shape:
        if exp.ndim == 0:
            raise AssertionError(f"{what} should be a single number, got an array of shape {act.shape}")
        raise AssertionError(f"{what} has shape {act.shape} but should have shape {exp.shape}")
    if not np.all(np.isfinite(act)):
        bad = int(np.size(act) - np.isfinite(act).sum())
        raise AssertionError(f"{what} contains {bad} NaN or infinite value(s)")
    err = np.abs(act - exp)
    tol = atol + rtol * np.abs(exp)
    if np.all(err <= tol):
        return
    if exp.ndim == 0:
        raise AssertionError(f"{what} is {float(act):.10g} but should be {float(exp):.10g}")
    i = np.unravel_index(int(np.argmax(err - tol)), err.shape)
    n_bad = int((err > tol).sum())
    raise AssertionError(f"{what} is wrong at {n_bad} of {err.size} entries; e.g. at index "
                         f"{tuple(int(k) for k in i)} it is {act[i]:.10g} but should be {exp[i]:.10g}")


def assert_raises(exc_type: type[BaseException], fn: Callable[..., Any], *args: Any,
                  what: str = "the call", **kwargs: Any) -> None:
    """Assert that fn(*args, **kwargs) raises `exc_type` (e.g. ValueError for bad input)."""
    try:
        out = fn(*args, **kwargs)
    except exc_type:
        return
    except Exception as exc:  # the wrong exception is still a failed check, with a clear message
        raise AssertionError(f"{what} should raise {exc_type.__name__}, but raised "
                             f"{type(exc).__name__}: {_short(str(exc))}") from None
    raise AssertionError(f"{what} should raise {exc_type.__name__}, but returned {_short(repr(out))}")


def _short(text: str, n: int = MAX_MESSAGE_CHARS) -> str:
    text = str(text)
    return text if len(text) <= n else text[: n - 15] + " ...[truncated]"


# --------------------------------------------------------------------------------------------------
# running checks in child processes


def _context() -> Any:
    # fork starts in milliseconds and needs nothing picklable; spawn is the fallback elsewhere
    if "fork" in mp.get_all_start_methods():
        return mp.get_context("fork")
    return mp.get_context("spawn")


def _silence_output() -> None:
    """Send the child's stdout/stderr (Python and C level) to /dev/null: prints cannot flood the grader."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for fd in (1, 2):
        try:
            os.dup2(devnull, fd)
        except OSError:
            pass
    sys.stdout = open(os.devnull, "w")
    sys.stderr = sys.stdout


def _describe(exc: BaseException) -> str:
    if isinstance(exc, AssertionError):
        return str(exc) or "assertion failed (no message)"
    if isinstance(exc, NotImplementedError):
        return "not implemented yet (NotImplementedError)" + (f": {exc}" if str(exc) else "")
    # the deepest frame in the student's (or check's) code says where it went wrong
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _child(conn: Any, checks_path: str, index: int | None, student_path: str) -> None:
    """Child process: import the student's file, run check `index` (or only import when None)."""
    _silence_output()
    if "torch" in sys.modules:
        # a forked child cannot use the parent's intra-op thread pool (it would wait on it forever);
        # one thread, as torch's own DataLoader workers do
        sys.modules["torch"].set_num_threads(1)
    try:
        student = load_module(student_path)
    except BaseException as exc:
        conn.send((False, "student file failed to import: " + _short(_describe(exc))))
        return
    if index is None:
        conn.send((True, ""))
        return
    try:
        check = _load_checks(Path(checks_path))[index]
        check.fn(student)
    except BaseException as exc:  # SystemExit, KeyboardInterrupt from student code fail the check too
        conn.send((False, _short(_describe(exc))))
        return
    conn.send((True, ""))


def _run_isolated(checks_path: Path, index: int | None, student_path: Path,
                  timeout_s: float) -> tuple[bool, str]:
    ctx = _context()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, str(checks_path), index, str(student_path)),
                       daemon=True)
    proc.start()
    send.close()
    try:
        if recv.poll(timeout_s):
            try:
                passed, message = recv.recv()
            except EOFError:  # the child died before it could answer (os._exit, a crash)
                proc.join(1.0)
                passed, message = False, f"the check's process ended without a result (exit code {proc.exitcode})"
        else:
            passed, message = False, f"timed out after {timeout_s:g} s (an endless loop, or far too slow)"
    finally:
        if proc.is_alive():
            proc.terminate()
            proc.join(1.0)
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
        recv.close()
    return bool(passed), str(message)


def _load_checks(checks_path: Path) -> list[Check]:
    try:
        module = load_module(checks_path)
    except Exception as exc:  # a broken checks.py is an invalid exercise, not a student's failure
        raise ValueError(f"{checks_path} failed to import: {type(exc).__name__}: {exc}") from None
    checks = getattr(module, "CHECKS", None)
    if not isinstance(checks, (list, tuple)) or not checks:
        raise ValueError(f"{checks_path} must define CHECKS, a non-empty list of Check(name, points, fn)")
    names = set()
    for c in checks:
        # duck-typed, so checks written against `t2f_lite.grading.Check` work under `python -m` too
        if not (isinstance(getattr(c, "name", None), str) and callable(getattr(c, "fn", None))
                and isinstance(getattr(c, "points", None), (int, float))):
            raise ValueError(f"{checks_path}: every entry of CHECKS must be a Check(name, points, fn), "
                             f"got {c!r}")
        if not (math.isfinite(c.points) and c.points > 0):
            raise ValueError(f"{checks_path}: check {c.name!r} must be worth a positive number of points")
        if c.name in names:
            raise ValueError(f"{checks_path}: two checks are named {c.name!r}")
        names.add(c.name)
    return list(checks)


def grade(exercise_dir: str | os.PathLike, student_path: str | os.PathLike | None = None,
          timeout_s: float = 10.0) -> dict:
    """Grade a student's file against `exercise_dir/checks.py`; each check in its own timed process.

    Returns {"exercise", "score", "max_score", "checks": [{"name", "points", "earned", "passed",
    "message"}]}. Raises ValueError / FileNotFoundError only when the exercise itself is invalid.
    """
    exercise_dir = Path(exercise_dir)
    if not exercise_dir.is_dir():
        raise FileNotFoundError(f"exercise folder not found: {exercise_dir}")
    checks_path = exercise_dir / "checks.py"
    if not checks_path.is_file():
        raise FileNotFoundError(f"{exercise_dir} is not an exercise: it has no checks.py")
    if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0):
        raise ValueError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
    checks = _load_checks(checks_path)
    student = Path(student_path) if student_path is not None else exercise_dir / "student.py"

    import_error = ""
    if not student.is_file():
        import_error = f"student file not found: {student}"
    else:
        ok, msg = _run_isolated(checks_path, None, student, timeout_s)
        if not ok:
            import_error = msg if msg.startswith("student file") else f"student file failed to import: {msg}"

    rows = []
    for i, check in enumerate(checks):
        if import_error:
            passed, message = False, import_error
        else:
            passed, message = _run_isolated(checks_path, i, student, timeout_s)
        rows.append({"name": check.name, "points": float(check.points),
                     "earned": float(check.points) if passed else 0.0,
                     "passed": passed, "message": message})
    return {"exercise": exercise_dir.resolve().name,
            "score": float(sum(r["earned"] for r in rows)),
            "max_score": float(sum(r["points"] for r in rows)),
            "checks": rows}


# --------------------------------------------------------------------------------------------------
# reporting


def report(result: dict) -> str:
    """The fixed-width score table of a `grade` result (failure messages under their check)."""
    width = max([len("check")] + [len(r["name"]) for r in result["checks"]])
    width = min(width, 48)
    lines = [f"{result['exercise']}: {result['score']:g} / {result['max_score']:g} points", ""]
    lines.append(f"  {'check':<{width}}  {'points':>6}  {'earned':>6}  result")
    lines.append(f"  {'-' * width}  {'-' * 6}  {'-' * 6}  ------")
    for r in result["checks"]:
        name = r["name"] if len(r["name"]) <= width else r["name"][: width - 3] + "..."
        lines.append(f"  {name:<{width}}  {r['points']:>6g}  {r['earned']:>6g}  "
                     f"{'pass' if r['passed'] else 'FAIL'}")
        if not r["passed"] and r["message"]:
            for part in textwrap.wrap(r["message"], width=max(40, width + 20)) or [""]:
                lines.append(f"      {part}")
    lines.append(f"  {'-' * width}  {'-' * 6}  {'-' * 6}  ------")
    lines.append(f"  {'total':<{width}}  {result['max_score']:>6g}  {result['score']:>6g}")
    return "\n".join(lines)


def grade_in_notebook(exercise_dir: str | os.PathLike, student_path: str | os.PathLike | None = None,
                      timeout_s: float = 10.0) -> None:
    """Grade and print the score table (for a notebook's last cell); returns None."""
    print(report(grade(exercise_dir, student_path, timeout_s=timeout_s)))


def main(argv: list[str] | None = None) -> int:
    """CLI: `python -m t2f_lite grade EXERCISE_DIR [--student FILE] [--json] [--timeout S]`.

    Exit code 0 whatever the score (an autograder reads the score), 2 when the exercise is invalid.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "grade":
        argv = argv[1:]
    parser = argparse.ArgumentParser(prog="python -m t2f_lite grade",
                                     description="Grade a student's exercise file.")
    parser.add_argument("exercise_dir", help="an exercise folder, e.g. exercises/ex01_fold_metrics")
    parser.add_argument("--student", default=None, help="the student's file (default: EXERCISE_DIR/student.py)")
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


def cli(argv: list[str] | None = None) -> int:
    """Entry point used by t2f_lite.cli for `python -m t2f_lite grade ...` (same as main)."""
    return main(argv)


if __name__ == "__main__":
    from t2f_lite.grading import main as _main  # the package's module, so Check is the one checks.py sees

    sys.exit(_main())

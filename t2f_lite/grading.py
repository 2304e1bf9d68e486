"""The graded-exercise harness shared by every exercise in exercises/.

An exercise is a folder `exercises/exNN_topic/` holding the task text (README.md), the student's stub
(student.py) and the checks (checks.py): a list `CHECKS` of `Check`s worth points and `REFERENCE`, the
library's own functions under the stub's names (the reference answer is always the library's).

A check is a plain function `fn(impl, out)` that calls an implementation `impl` (the student's module
or REFERENCE) on seeded inputs and records what came back: `out.close(value, what, atol, rtol)` for
numbers and arrays, `out.equal(value, what)` for exact values (text, flags, pairs), `out.raises(
ValueError, impl.f, *args, what=...)` for bad input. The grader runs every check twice and compares
the two records:
- on REFERENCE, in a fresh Python process that never sees the student's file (once per exercise,
  cached in the grading process);
- on the student's file, in a child process of its own per check, with a timeout, its output sent to
  /dev/null and its records sent back as JSON (data, never code).
The comparison, with the reference's tolerances, is made here, in the grading process, which never
imports the student's file. So a student function that raises, returns garbage, prints a flood of
text or loops forever costs that check's points and never crashes or hangs the grader, and a student
file that patches the library (or this module) changes only its own answers, never the reference it
is compared with. (This is an isolation of the reference and of the comparison, not a security
sandbox: the student's file runs with the user's rights.) A student file that does not import scores
0, with the import error in the report.

The references are the library's own functions, so a student could hand them back: `from
t2f_lite.sim.metrics import mpd` as the whole answer, or `def mpd(a, b): return metrics.mpd(a, b)`.
In the student's process, before the student's file is imported, every library function behind
REFERENCE (the functions themselves, or those an adapter in checks.py calls) is replaced, in every
loaded t2f_lite module, by a guard that calls it through for everyone except code in the student's
file. A stub name bound to a library function (imported, aliased, wrapped by functools.partial or
functools.wraps) and a call from the student's file to a guarded function both fail the check that
reached them, with a message naming the function; the other checks are graded as usual. Library
functions that are not references (an exercise's README names the helpers it allows) are called
through untouched.

    python -m t2f_lite grade exercises/ex01_fold_metrics                 # the score table
    python -m t2f_lite grade exercises/ex01_fold_metrics --json          # one JSON object
    python -m t2f_lite grade exercises/ex01_fold_metrics --student my.py --timeout 5
"""
from __future__ import annotations

import importlib.util
import itertools
import json
import logging
import math
import multiprocessing as mp
import os
import subprocess
import sys
import textwrap
import traceback
import types
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Callable

import numpy as np

MAX_MESSAGE_CHARS = 400     # a check's message is cut here, so a flood of text cannot bury the table
MAX_RECORD_BYTES = 64 << 20  # what one check of a student may send back


@dataclass
class Check:
    """One graded check: `fn(impl, out)` records what `impl` returns; worth `points`."""

    name: str
    points: float
    fn: Callable[[Any, "Recorder"], None]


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
# what a check records


def _short(text: str, n: int = MAX_MESSAGE_CHARS) -> str:
    text = str(text)
    return text if len(text) <= n else text[: n - 15] + " ...[truncated]"


def _numeric(value: Any) -> dict:
    """A number or array as JSON data: {"shape", "data"}, {"none": True}, or {"type", "repr"} when
    it is neither (the grader's message then says what it was)."""
    if value is None:
        return {"none": True}
    if hasattr(value, "detach") and hasattr(value, "cpu"):      # a torch tensor
        value = value.detach().cpu().double().numpy()
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return {"type": type(value).__name__, "repr": _short(repr(value), 120)}
    return {"shape": list(arr.shape), "data": arr.ravel().tolist()}


def _plain(value: Any) -> Any:
    """A value as plain JSON data for an exact comparison (tuples become lists, numpy scalars
    numbers); anything else becomes {"type", "repr"}."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return {"type": type(value).__name__, "repr": _short(repr(value), 120)}


class Recorder:
    """What one run of a check records, in order: {"kind", "what", "value", ...} dicts of JSON data.
    The grader compares a student's records with the reference's, entry by entry."""

    def __init__(self) -> None:
        self.records: list[dict] = []

    def close(self, value: Any, what: str, atol: float = 1e-8, rtol: float = 1e-6) -> None:
        """A number or array, to equal the reference's within atol + rtol * |reference|."""
        self.records.append({"kind": "close", "what": what, "atol": atol, "rtol": rtol,
                             "value": _numeric(value)})

    def equal(self, value: Any, what: str, hint: str = "") -> None:
        """An exact value (text, a flag, a pair, a list of them), to equal the reference's; `hint`
        is the message when it does not."""
        self.records.append({"kind": "equal", "what": what, "hint": hint, "value": _plain(value)})

    def raises(self, exc_type: type[BaseException], fn: Callable[..., Any], *args: Any, what: str,
               **kwargs: Any) -> None:
        """Whether fn(*args, **kwargs) raises exc_type (e.g. ValueError for bad input), as the
        reference does."""
        try:
            out = fn(*args, **kwargs)
        except exc_type:
            outcome = {"raised": exc_type.__name__}
        except Exception as exc:
            outcome = {"other": f"{type(exc).__name__}: {_short(str(exc), 160)}"}
        else:
            outcome = {"returned": _short(repr(out), 160)}
        self.records.append({"kind": "raises", "what": what, "expected": exc_type.__name__, "value": outcome})


# --------------------------------------------------------------------------------------------------
# comparing the records (in the grading process)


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


def _compare_raises(got: dict, ref: dict) -> None:
    what, name = ref["what"], ref["expected"]
    if got.get("raised") == name:
        return
    if "other" in got:
        raise AssertionError(f"{what} should raise {name}, but raised {got['other']}")
    if "returned" in got:
        raise AssertionError(f"{what} should raise {name}, but returned {got['returned']}")
    raise AssertionError(f"{what} should raise {name}")


def _array(data: dict) -> np.ndarray:
    return np.asarray(data["data"], dtype=np.float64).reshape(data["shape"])


def _compare(got: dict, ref: dict) -> None:
    """AssertionError with the student's message unless the record `got` matches the reference's."""
    what = ref["what"]
    if not isinstance(got, dict) or got.get("kind") != ref["kind"]:
        raise AssertionError(f"{what}: the check recorded something else for your answer")
    value, want = got.get("value"), ref["value"]
    if ref["kind"] == "close":
        if not isinstance(value, dict):
            raise AssertionError(f"{what}: the check recorded something else for your answer")
        if value.get("none"):
            raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
        if "type" in value:
            exp = _array(want)
            kind = "a number" if exp.ndim == 0 else f"an array of shape {exp.shape}"
            raise AssertionError(f"{what} should be {kind}, got {value['type']}: {value.get('repr', '')}")
        try:
            act = _array(value)
        except (KeyError, TypeError, ValueError):
            raise AssertionError(f"{what}: the check recorded something else for your answer") from None
        assert_close(act, _array(want), atol=ref["atol"], rtol=ref["rtol"], what=what)
    elif ref["kind"] == "equal":
        if value == want:
            return
        if value is None:
            raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
        raise AssertionError(ref["hint"] or f"{what} is {_short(_show(value), 160)} but should be "
                                            f"{_short(_show(want), 160)}")
    else:
        _compare_raises(value if isinstance(value, dict) else {}, ref)


def _show(value: Any) -> str:
    if isinstance(value, dict) and set(value) == {"type", "repr"}:
        return f"a {value['type']}: {value['repr']}"
    return repr(tuple(value) if isinstance(value, list) else value)


def compare_records(student: dict, reference: list[dict]) -> tuple[bool, str]:
    """(passed, message) of a student's run {"records", "error"} against the reference's records:
    the first record that differs, or the student's error, fails the check."""
    records = student.get("records") if isinstance(student, dict) else None
    if not isinstance(records, list):
        return False, "the check's process sent no records"
    for got, ref in zip(records, reference):
        try:
            _compare(got, ref)
        except AssertionError as exc:
            return False, _short(str(exc))
    if student.get("error"):
        return False, _short(str(student["error"]))
    if len(records) != len(reference):
        return False, f"the check recorded {len(records)} results of your code, the reference {len(reference)}"
    return True, ""


# --------------------------------------------------------------------------------------------------
# the reference run (a fresh process, never the student's)

_REFERENCE_CACHE: dict = {}
_REFERENCE_SCRIPT = ("import sys; from t2f_lite.grading import reference_main; "
                     "sys.exit(reference_main(sys.argv[1]))")


def reference_main(checks_path: str) -> int:
    """The reference process: run every check of `checks_path` on its REFERENCE and print
    {"records": [[...] per check]} or {"error": ...} as one JSON line on stdout."""
    stdout, sys.stdout = sys.stdout, sys.stderr     # a print in a check cannot corrupt the answer
    try:
        checks, reference = _load_checks(Path(checks_path), with_reference=True)
        records = []
        for c in checks:
            rec = Recorder()
            try:
                c.fn(reference, rec)
                wrong = [r["what"] for r in rec.records if r["kind"] == "raises" and "raised" not in r["value"]]
                if wrong:
                    raise AssertionError(f"the reference does not raise for {wrong[0]}")
            except Exception as exc:
                answer = {"error": f"check {c.name!r} fails on the library's reference: {_describe(exc)}"}
                break
            records.append(rec.records)
        else:
            answer = {"records": records}
    except ValueError as exc:
        answer = {"error": str(exc)}
    stdout.write(json.dumps(answer) + "\n")
    stdout.flush()
    return 0


def reference_records(checks_path: str | os.PathLike, timeout_s: float = 300.0) -> list[list[dict]]:
    """Every check's records on the exercise's REFERENCE, from a fresh Python process (cached per
    checks file and modification time). ValueError if the exercise is broken."""
    path = Path(checks_path).resolve()
    stat = path.stat()
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    if key not in _REFERENCE_CACHE:
        # this process's t2f_lite, one thread as in the student's children
        package_root = str(Path(__file__).resolve().parents[1])
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "PYTHONPATH": os.pathsep.join(p for p in (package_root, os.environ.get("PYTHONPATH")) if p)}
        try:
            proc = subprocess.run([sys.executable, "-c", _REFERENCE_SCRIPT, str(path)], capture_output=True,
                                  text=True, timeout=timeout_s, env=env, cwd=str(path.parent))
        except subprocess.TimeoutExpired:
            raise ValueError(f"{path}: the reference run took longer than {timeout_s:g} s") from None
        lines = proc.stdout.strip().splitlines()
        try:
            answer = json.loads(lines[-1])
        except (IndexError, json.JSONDecodeError):
            raise ValueError(f"{path}: the reference run failed: {_short(proc.stderr.strip()[-600:])}") from None
        if "error" in answer:
            raise ValueError(f"{path}: {answer['error']}")
        _REFERENCE_CACHE[key] = answer["records"]
    return _REFERENCE_CACHE[key]


# --------------------------------------------------------------------------------------------------
# the reference may not be handed back (in the student's process)


class ReferenceUsed(BaseException):
    """The student's code handed back or called the library's own reference. A BaseException, so that
    the student's `except Exception` (or a check's Recorder.raises) cannot swallow it."""


def _library_function(obj: Any) -> bool:
    return (isinstance(obj, types.FunctionType) and isinstance(getattr(obj, "__module__", None), str)
            and obj.__module__.startswith("t2f_lite") and not obj.__module__.startswith("t2f_lite.grading"))


def reference_functions(reference: Any) -> list[types.FunctionType]:
    """The library functions behind an exercise's REFERENCE: each entry that is one, and for an adapter
    written in checks.py (a lambda, a small function), the t2f_lite functions its code names and the
    function of the stub's name in the t2f_lite modules it names."""
    found: dict[int, types.FunctionType] = {}
    for stub, entry in vars(reference).items():
        if _library_function(entry):
            found[id(entry)] = entry
            continue
        code, env = getattr(entry, "__code__", None), getattr(entry, "__globals__", {})
        if code is None:
            continue
        for name in code.co_names:
            obj = env.get(name)
            if _library_function(obj):
                found[id(obj)] = obj
            elif isinstance(obj, types.ModuleType) and obj.__name__.startswith("t2f_lite"):
                for attr in (*code.co_names, stub):
                    fn = getattr(obj, attr, None)
                    if _library_function(fn):
                        found[id(fn)] = fn
    return list(found.values())


def _label(fn: Any) -> str:
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', getattr(fn, '__name__', '?'))}"


def _unwrap(obj: Any) -> Any:
    """What a callable stands for: through functools.partial, bound methods and functools.wraps."""
    for _ in range(20):
        if isinstance(obj, partial):
            obj = obj.func
        elif isinstance(obj, types.MethodType):
            obj = obj.__func__
        elif getattr(obj, "__wrapped__", None) is not None:      # a guard has none
            obj = obj.__wrapped__
        else:
            return obj
    return obj


def _guard(fn: types.FunctionType, student_files: set[str], used: list[str]) -> Callable:
    """`fn` for every caller except code in the student's file, which gets ReferenceUsed."""
    label = _label(fn)

    def guard(*args: Any, **kwargs: Any) -> Any:
        caller = sys._getframe(1).f_code
        if caller.co_filename in student_files:
            where = {"<module>": "your file, at import,", "<lambda>": "a lambda of your file"}.get(
                caller.co_name, f"your {caller.co_name}")
            message = (f"{where} calls {label}, the library's own reference: a wrapper around the "
                       "reference is not an implementation (0 points for the checks that reach it)")
            used.append(message)
            raise ReferenceUsed(message)
        return fn(*args, **kwargs)

    guard.__name__, guard.__qualname__, guard.__doc__ = fn.__name__, fn.__qualname__, fn.__doc__
    guard.__module__ = fn.__module__
    guard._t2f_reference = label
    return guard


def _install_guards(reference: Any, student_path: Path, used: list[str]) -> dict[int, Any]:
    """Replace every reference function in every loaded t2f_lite module by its guard (module
    docstring); returns {id of a reference function or of its guard: that guard}."""
    student_files = {str(student_path), os.path.realpath(student_path)}
    guards = {}
    for fn in reference_functions(reference):
        g = _guard(fn, student_files, used)
        guards[id(fn)] = guards[id(g)] = g
    for name, module in list(sys.modules.items()):
        if not (name == "t2f_lite" or name.startswith("t2f_lite.")) or name.startswith("t2f_lite.grading"):
            continue
        for attr, value in list(vars(module).items()):
            if id(value) in guards and not hasattr(value, "_t2f_reference"):
                setattr(module, attr, guards[id(value)])
    return guards


def _refuse_handed_back(student: types.ModuleType, reference: Any, guards: dict[int, Any],
                        checks_path: Path, used: list[str]) -> dict[str, str]:
    """Every stub name of the student's module that is the library's reference (or another library
    function, or a function of checks.py) rather than a function of the student's file: it is replaced
    by a function that raises ReferenceUsed with the message. Returns {name: message}."""
    refused = {}
    checks_file = os.path.realpath(checks_path)
    for name in vars(reference):
        obj = getattr(student, name, None)
        target = _unwrap(obj)
        if obj is None or not callable(obj):
            continue
        if id(target) in guards:
            what = f"{guards[id(target)]._t2f_reference}, the library's own reference"
        elif _library_function(target):
            what = f"the library's {_label(target)}"
        elif isinstance(target, types.FunctionType) and os.path.realpath(target.__code__.co_filename) == checks_file:
            what = f"the checks' own {target.__qualname__}"
        else:
            continue
        message = (f"{name} is {what}, imported instead of written in your file: the reference handed "
                   "back is not an answer (0 points for the checks that call it)")

        def refusal(*args: Any, _message: str = message, **kwargs: Any) -> Any:
            used.append(_message)
            raise ReferenceUsed(_message)

        setattr(student, name, refusal)
        refused[name] = message
    return refused


# --------------------------------------------------------------------------------------------------
# the student's runs (a child process per check)


def _context() -> Any:
    # fork starts in milliseconds and needs nothing picklable; spawn is the fallback elsewhere
    if "fork" in mp.get_all_start_methods():
        return mp.get_context("fork")
    return mp.get_context("spawn")


def _silence_output() -> None:
    """Send the child's stdout/stderr (Python and C level) to /dev/null: prints cannot flood the
    grader. In a Jupyter kernel the log handlers write to a saved copy of the real stderr
    (ipykernel's `_original_stdstream_copy`): that goes to /dev/null too, and logging is off."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    fds = [1, 2] + [getattr(s, "_original_stdstream_copy", None) for s in (sys.__stdout__, sys.__stderr__)]
    for fd in fds:
        if isinstance(fd, int):
            try:
                os.dup2(devnull, fd)
            except OSError:
                pass
    sys.stdout = open(os.devnull, "w")
    sys.stderr = sys.stdout
    logging.disable(logging.CRITICAL)


def _describe(exc: BaseException) -> str:
    if isinstance(exc, AssertionError):
        return str(exc) or "assertion failed (no message)"
    if isinstance(exc, ReferenceUsed):
        return str(exc)
    if isinstance(exc, NotImplementedError):
        return "not implemented yet (NotImplementedError)" + (f": {exc}" if str(exc) else "")
    # the deepest frame in the student's (or check's) code says where it went wrong
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _child(conn: Any, checks_path: str, index: int | None, student_path: str) -> None:
    """Child process: import the student's file, run check `index` on it (or only import when None)
    and send {"records", "error"} back as JSON bytes."""
    _silence_output()
    if "torch" in sys.modules:
        # a forked child cannot use the parent's intra-op thread pool (it would wait on it forever);
        # one thread, as torch's own DataLoader workers do
        sys.modules["torch"].set_num_threads(1)
    rec = Recorder()
    used: list[str] = []
    try:
        # the checks and the guards of the reference first: the student's file imports guards
        checks, reference = _load_checks(Path(checks_path), with_reference=True)
        guards = _install_guards(reference, Path(student_path), used)
    except BaseException as exc:
        conn.send_bytes(json.dumps({"error": _short(f"the exercise's checks failed: {_describe(exc)}")}).encode())
        return
    try:
        student = load_module(student_path)
        _refuse_handed_back(student, reference, guards, Path(checks_path), used)
    except BaseException as exc:
        conn.send_bytes(json.dumps({"import_error": _short(_describe(exc))}).encode())
        return
    error = ""
    if index is not None:
        try:
            checks[index].fn(student, rec)
        except BaseException as exc:  # SystemExit, KeyboardInterrupt from student code fail the check too
            error = _short(_describe(exc))
        if used:                        # even when the student's code caught ReferenceUsed itself
            error = _short(used[0])
    try:
        data = json.dumps({"records": rec.records, "error": error}).encode()
    except (TypeError, ValueError) as exc:
        data = json.dumps({"records": [], "error": f"the check's records could not be sent: {exc}"}).encode()
    conn.send_bytes(data)


def _run_isolated(checks_path: Path, index: int | None, student_path: Path, timeout_s: float) -> dict:
    """The child's answer (a dict of JSON data), or {"error": why there is none}."""
    ctx = _context()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, str(checks_path), index, str(student_path)),
                       daemon=True)
    proc.start()
    send.close()
    try:
        if recv.poll(timeout_s):
            try:
                answer = json.loads(recv.recv_bytes(MAX_RECORD_BYTES).decode())
            except EOFError:  # the child died before it could answer (os._exit, a crash)
                proc.join(1.0)
                answer = {"error": f"the check's process ended without a result (exit code {proc.exitcode})"}
            except (OSError, ValueError, UnicodeDecodeError):
                answer = {"error": f"the check's process sent more than {MAX_RECORD_BYTES >> 20} MB or "
                                   "no readable result"}
        else:
            answer = {"error": f"timed out after {timeout_s:g} s (an endless loop, or far too slow)"}
    finally:
        if proc.is_alive():
            proc.terminate()
            proc.join(1.0)
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
        recv.close()
    return answer if isinstance(answer, dict) else {"error": "the check's process sent no result"}


def _load_checks(checks_path: Path, with_reference: bool = False):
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
    if not with_reference:
        return list(checks)
    if getattr(module, "REFERENCE", None) is None:
        raise ValueError(f"{checks_path} must define REFERENCE: the library's functions under the "
                         "names of the student's stub")
    return list(checks), module.REFERENCE


def grade(exercise_dir: str | os.PathLike, student_path: str | os.PathLike | None = None,
          timeout_s: float = 10.0) -> dict:
    """Grade a student's file against `exercise_dir/checks.py` (the module docstring says how).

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
    reference = reference_records(checks_path)        # before any student code runs anywhere
    if len(reference) != len(checks):
        raise ValueError(f"{checks_path}: the reference run recorded {len(reference)} checks of {len(checks)}")
    student = Path(student_path) if student_path is not None else exercise_dir / "student.py"

    import_error = ""
    if not student.is_file():
        import_error = f"student file not found: {student}"
    else:
        answer = _run_isolated(checks_path, None, student, timeout_s)
        if "import_error" in answer:
            import_error = "student file failed to import: " + str(answer["import_error"])
        elif answer.get("error"):
            import_error = "student file failed to import: " + str(answer["error"])

    rows = []
    for i, check in enumerate(checks):
        if import_error:
            passed, message = False, _short(import_error)
        else:
            answer = _run_isolated(checks_path, i, student, timeout_s)
            if "import_error" in answer:
                passed, message = False, _short("student file failed to import: " + str(answer["import_error"]))
            elif "records" not in answer:
                passed, message = False, _short(str(answer.get("error", "no result")))
            else:
                passed, message = compare_records(answer, reference[i])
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


def find_exercise(name: str, start: str | os.PathLike | None = None) -> Path:
    """The folder exercises/<name> of the clone a notebook runs in: the first one found in `start`
    (default: the current directory, where Jupyter starts a notebook's kernel) or a folder above it.
    FileNotFoundError says where it looked."""
    here = Path.cwd() if start is None else Path(start)
    here = here.resolve()
    for folder in (here, *here.parents):
        if (folder / "exercises" / name / "checks.py").is_file():
            return folder / "exercises" / name
    raise FileNotFoundError(f"no exercises/{name}/checks.py in {here} or any folder above it; start the "
                            "notebook inside a clone of t2f_lite, or pass the exercise folder's path")


def grade_in_notebook(exercise_dir: str | os.PathLike, student_path: str | os.PathLike | None = None,
                      timeout_s: float = 10.0) -> None:
    """Grade and print the score table (for a notebook's last cell); returns None."""
    print(report(grade(exercise_dir, student_path, timeout_s=timeout_s)))

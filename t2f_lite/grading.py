"""The graded-exercise harness shared by every exercise in exercises/.

An exercise is a folder `exercises/exNN_topic/` holding the task text (README.md), the student's stub
(student.py) and the checks (checks.py): a list `CHECKS` of `Check`s worth points and `REFERENCE`, the
library's own functions under the stub's names (the reference answer is always the library's). A
check never calls the reference itself in the student's process (it would be refused there): its
inputs come from seeds and from library functions that are not the exercise's reference.

A check is a plain function `fn(impl, out)` that calls an implementation `impl` (the student's module
or REFERENCE) on seeded inputs and records what came back: `out.close(value, what, atol, rtol)` for
numbers and arrays, `out.equal(value, what)` for exact values (text, flags, pairs), `out.raises(
ValueError, impl.f, *args, what=...)` for bad input, `out.below(value, limit, what)` for a property
(an error after N iterations, a loss after N steps); each takes a `hint` (which property, where to
look) that the failure message adds. The grader runs every check twice and compares
the two records:
- on REFERENCE, in a fresh Python process that never sees the student's file (once per exercise,
  cached in the grading process);
- on the student's file, in a child process of its own per check, with a timeout (the file's import
  is timed first, on its own; a check's limit adds twice that import time), its output sent to
  /dev/null and its records sent back as JSON (data, never code).
The comparison, with the reference's tolerances, is made here, in the grading process, which never
imports the student's file. So a student function that raises, returns garbage, prints a flood of
text or loops forever costs that check's points and never crashes or hangs the grader, and a student
file that patches the library (or this module) changes only its own answers, never the reference it
is compared with. (This is an isolation of the reference and of the comparison, not a security
sandbox: the student's file runs with the user's rights.) A student file that does not import scores
0, with the import error in the report.

The checks always come from the library's own copy of the exercise, exercises/<name>/checks.py of
the clone this package is imported from, found by the name of the folder it is given; its SHA-256
(CHECKS_SHA256) must match, and a checks.py in the student's folder that differs is ignored with a
notice in the report. A check may `provide` stub names: in that check the grader lends the student's
module the REFERENCE entries under those names (fold_target then runs on the reference's reflect), so
one bug costs only the checks about it.

The references are the library's own functions, so a student could hand them back: `from
t2f_lite.sim.metrics import mpd` as the whole answer, a wrapper around it, `importlib.reload` of its
module, `getattr`, or its code compiled under another file name. In the student's process, from the
moment its file starts to import, a trace function (sys.settrace) looks at every Python function that
starts: one whose code is a reference's code (by its fingerprint: name, bytecode, names and
constants, so a reloaded or recompiled copy is the same code) fails the check that reached it, with
a message naming the reference, unless the call comes from what the check lent. The check's process
then sends that message at once, so catching the refusal does not help. An audit hook (which cannot
be removed) refuses to switch the trace function off, to start a process or a thread (the reference
could run there unseen) and to rewrite this module's code. Library functions that are not references
(an exercise's README names the helpers it allows) run as usual. This holds against code that uses
Python as a student does; it is not a sandbox: code that takes the grader apart inside its own
process (ctypes, the garbage collector's object lists, the trace function's closure) is not stopped,
and neither is copying the reference's text by hand, which is plagiarism.

    python -m t2f_lite grade exercises/ex01_fold_metrics                 # the score table
    python -m t2f_lite grade exercises/ex01_fold_metrics --json          # one JSON object
    python -m t2f_lite grade exercises/ex01_fold_metrics --student my.py --timeout 5
"""
from __future__ import annotations

import _thread
import hashlib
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
import threading
import time
import traceback
import types
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Callable

import numpy as np

MAX_MESSAGE_CHARS = 400     # a check's message is cut here, so a flood of text cannot bury the table
MAX_RECORD_BYTES = 64 << 20  # what one check of a student may send back

# the SHA-256 of each exercise's checks.py (line ends as \n): the library's own copy, so a changed
# copy is noticed (tests/test_grading.py keeps this table true)
CHECKS_SHA256 = {
    "ex01_fold_metrics": "c333fcfa498f36c2b321078ba5db811859981a5b134fdbff54d6860d05eb6479",
    "ex02_instruction_and_heatmap": "c25e1d5b78e9c6fd8aab77df12df4bf1a2b96ba8f185474767beef74b47e97b3",
    "ex03_dora": "45eedc7d6cd8be15aa105cd5211d2c90bdad0f4ce0010bb9c4479ac1578a4aba",
    "ex04_cross_attention": "43149393d50f48bb59072a1a68cc9fb258c262d63a50a6992527b121049235a6",
    "ex05_plan_parser": "64f02349d3889623d1eee3e968fd8ab7a2f58966255030e1104cad9c84036996",
    "ex06_pixel_to_3d": "5d735da32f6fd7715dfe55993079e391e2ff8375ea756974488b32ae8305cf3b",
    "ex07_ik_step": "68e5c20934d210bdeca57e702c17de204b6547e2f66ee6f4d7051aa3ce1bb49d",
    "ex08_sigmoid_loss": "1422837e5ff401dfe317e3a606739a50f1a0b2766ff9fc4a9d885ae19250990e",
    "ex09_cun_decoder": "407e60525ea5b9e4b32138357441ed9fb2e5594f7ed31560654d7e7a89fd31d4",
    "ex10_heatmap_bce": "bbcd4dffd0ab4839ba4c62aa9586ab6918bb642a6b34da5fa5f0952642459733",
}


@dataclass
class Check:
    """One graded check: `fn(impl, out)` records what `impl` returns; worth `points`."""

    name: str
    points: float
    fn: Callable[[Any, "Recorder"], None]
    provide: tuple[str, ...] = ()   # stub names the grader lends the student's file from REFERENCE in this check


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

    def close(self, value: Any, what: str, atol: float = 1e-8, rtol: float = 1e-6, hint: str = "") -> None:
        """A number or array, to equal the reference's within atol + rtol * |reference|; `hint` (where
        to look) is added to the message when it does not."""
        self.records.append({"kind": "close", "what": what, "atol": atol, "rtol": rtol, "hint": hint,
                             "value": _numeric(value)})

    def below(self, value: Any, limit: float, what: str, hint: str = "") -> None:
        """A property, not a sameness: the number `value` must be finite and at most `limit` (the
        reference's record sets the limit), e.g. an error after N iterations or a loss after N steps."""
        self.records.append({"kind": "below", "what": what, "limit": float(limit), "hint": hint,
                             "value": _numeric(value)})

    def equal(self, value: Any, what: str, hint: str = "") -> None:
        """An exact value (text, a flag, a pair, a list of them), to equal the reference's; `hint`
        is the message when it does not."""
        self.records.append({"kind": "equal", "what": what, "hint": hint, "value": _plain(value)})

    def raises(self, exc_type: type[BaseException], fn: Callable[..., Any], *args: Any, what: str,
               hint: str = "", **kwargs: Any) -> None:
        """Whether fn(*args, **kwargs) raises exc_type (e.g. ValueError for bad input), as the
        reference does; `hint` is added to the message when it does not."""
        try:
            out = fn(*args, **kwargs)
        except exc_type:
            outcome = {"raised": exc_type.__name__}
        except Exception as exc:
            outcome = {"other": f"{type(exc).__name__}: {_short(str(exc), 160)}"}
        else:
            outcome = {"returned": _short(repr(out), 160)}
        self.records.append({"kind": "raises", "what": what, "expected": exc_type.__name__, "hint": hint,
                             "value": outcome})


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
    tail = f"; {ref['hint']}" if ref.get("hint") else ""
    if got.get("raised") == name:
        return
    if "other" in got:
        raise AssertionError(f"{what} should raise {name}, but raised {got['other']}{tail}")
    if "returned" in got:
        raise AssertionError(f"{what} should raise {name}, but returned {got['returned']}{tail}")
    raise AssertionError(f"{what} should raise {name}{tail}")


def _compare_below(value: Any, ref: dict) -> None:
    what, limit, hint = ref["what"], ref["limit"], ref.get("hint", "")
    tail = f"; {hint}" if hint else ""
    if not isinstance(value, dict) or value.get("none"):
        raise AssertionError(f"{what} is None: did the function forget to `return` its answer?{tail}")
    try:
        got = float(np.asarray(_array(value), dtype=np.float64).reshape(()))
    except (KeyError, TypeError, ValueError):
        raise AssertionError(f"{what} should be a single number{tail}") from None
    if not math.isfinite(got):
        raise AssertionError(f"{what} is {got} (not finite), it should be at most {limit:.3g}{tail}")
    if got > limit:
        raise AssertionError(f"{what} is {got:.4g}, above its limit {limit:.3g}{tail}")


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
        try:
            assert_close(act, _array(want), atol=ref["atol"], rtol=ref["rtol"], what=what)
        except AssertionError as exc:
            raise AssertionError(f"{exc}; {ref['hint']}" if ref.get("hint") else str(exc)) from None
    elif ref["kind"] == "below":
        _compare_below(value, ref)
    elif ref["kind"] == "equal":
        if value == want:
            return
        if value is None:
            raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
        base = f"{what} is {_short(_show(value), 160)} but should be {_short(_show(want), 160)}"
        raise AssertionError(f"{base}; {ref['hint']}" if ref.get("hint") else base)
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
                for r in rec.records:
                    if r["kind"] == "below":
                        _compare_below(r["value"], r)      # the reference must have the property itself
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
    """The student's code handed back or ran the library's own reference. A BaseException, so that
    the student's `except Exception` (or a check's Recorder.raises) cannot swallow it."""


def _library_function(obj: Any) -> bool:
    return (isinstance(obj, types.FunctionType) and isinstance(getattr(obj, "__module__", None), str)
            and obj.__module__.startswith("t2f_lite") and not obj.__module__.startswith("t2f_lite.grading"))


def _class_functions(cls: type) -> list[types.FunctionType]:
    return [f for f in vars(cls).values() if _library_function(f)]


def reference_functions(reference: Any) -> list[types.FunctionType]:
    """The library functions behind an exercise's REFERENCE: each entry that is one (a library class:
    its methods), and for an adapter written in checks.py (a lambda, a small function), the t2f_lite
    functions and classes its code names and the function of the stub's name in the t2f_lite modules
    it names."""
    found: dict[int, types.FunctionType] = {}

    def add(obj: Any) -> None:
        if _library_function(obj):
            found[id(obj)] = obj
        elif isinstance(obj, type) and obj.__module__.startswith("t2f_lite"):
            for f in _class_functions(obj):
                found[id(f)] = f

    for stub, entry in vars(reference).items():
        if _library_function(entry) or isinstance(entry, type):
            add(entry)
            continue
        code, env = getattr(entry, "__code__", None), getattr(entry, "__globals__", {})
        if code is None:
            continue
        for name in code.co_names:
            obj = env.get(name)
            if isinstance(obj, types.ModuleType) and obj.__name__.startswith("t2f_lite"):
                for attr in (*code.co_names, stub):
                    fn = getattr(obj, attr, None)
                    if _library_function(fn) or (isinstance(fn, type) and attr in code.co_names):
                        add(fn)
            else:
                add(obj)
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
        elif getattr(obj, "__wrapped__", None) is not None:
            obj = obj.__wrapped__
        else:
            return obj
    return obj


def _fingerprint(code: types.CodeType) -> tuple:
    """What a function's code is, wherever and under whatever file name it was compiled: its name,
    bytecode, names, variables and constants (nested code objects by their own fingerprint)."""
    consts = tuple(_fingerprint(c) if isinstance(c, types.CodeType) else (type(c).__name__, c)
                   for c in code.co_consts)
    return code.co_name, code.co_code, code.co_names, code.co_varnames, consts


def _code_objects(module: types.ModuleType) -> set[int]:
    """The ids of every code object defined in a loaded module's file (functions, lambdas, nested)."""
    out: set[int] = set()

    def walk(code: types.CodeType) -> None:
        if id(code) not in out:
            out.add(id(code))
            for c in code.co_consts:
                if isinstance(c, types.CodeType):
                    walk(c)

    for obj in vars(module).values():
        if isinstance(obj, types.FunctionType) and obj.__module__ == module.__name__:
            walk(obj.__code__)
    for check in getattr(module, "CHECKS", ()):               # checks written as lambdas
        if isinstance(getattr(check, "fn", None), types.FunctionType):
            walk(check.fn.__code__)
    return out


_PROCESS_EVENTS = ("os.system", "os.exec", "os.fork", "os.forkpty", "os.posix_spawn", "os.spawn",
                   "subprocess.Popen", "pty.spawn", "_thread.start_new_thread", "_thread.start_joinable_thread")


def _arm_guard(reference: Any, checks_module: types.ModuleType, student_path: Path, send: Callable[[str], None]):
    """The guard of the student's process (module docstring). Returns (lend, refuse, armed):
    `lend(entry)` wraps a REFERENCE entry so the student's file may call it in this check (its
    `provide`), `refuse(message)` fails the check now, `armed()` is True while the trace function is
    in place. Everything the trace function uses is bound here, not looked up in this module, so a
    student file that patches t2f_lite.grading does not change it."""
    refs = reference_functions(reference)
    labels = {_fingerprint(fn.__code__): _label(fn) for fn in refs}
    ref_names = frozenset(fn.__code__.co_name for fn in refs)
    stub_of = {_label(fn): stub for stub, fn in vars(reference).items() if _library_function(fn)}
    adapters = frozenset(id(e.__code__) for e in vars(reference).values()
                         if isinstance(e, types.FunctionType) and not _library_function(e))
    checks_codes = frozenset(_code_objects(checks_module))
    student_files = frozenset({str(student_path), os.path.realpath(student_path)})
    grading_file = __file__
    refused: list[str] = []
    lent: dict[int, Any] = {}
    cache: dict[int, tuple] = {}          # id(code) -> (code, its reference label or "")
    fingerprint, settrace, gettrace, basename = _fingerprint, sys.settrace, sys.gettrace, os.path.basename
    Refused = ReferenceUsed

    def verdict(code: types.CodeType) -> str:
        hit = cache.get(id(code))
        if hit is None:
            label = labels.get(fingerprint(code), "") if code.co_name in ref_names else ""
            hit = cache[id(code)] = (code, label)
        return hit[1]

    def lend(entry: Any) -> Callable:
        def lent_reference(*args: Any, **kwargs: Any) -> Any:
            return entry(*args, **kwargs)
        lent[id(entry)] = entry
        return lent_reference

    lend_code = lend(None).__code__
    lent.clear()

    def refuse(message: str) -> None:
        if not refused:
            refused.append(message)
            send(message)
        raise Refused(message)

    def where(frame: Any) -> str:
        f = frame
        while f is not None:
            if f.f_code.co_filename in student_files:
                name = f.f_code.co_name
                return {"<module>": "your file, at import,", "<lambda>": "a lambda of your file"}.get(name, f"your {name}")
            f = f.f_back
        code = frame.f_code
        return f"your {code.co_name} (compiled as {basename(code.co_filename)})"

    def tracer(frame: Any, event: str, arg: Any) -> None:
        label = verdict(frame.f_code)
        if not label:
            return None
        f = frame.f_back
        while f is not None and (verdict(f.f_code) or id(f.f_code) in adapters):
            f = f.f_back
        if f is not None and f.f_code is lend_code and id(f.f_locals.get("entry")) in lent:
            return None                                   # the check lent this reference to the student
        caller = frame.f_back
        if caller is not None and id(caller.f_code) in checks_codes | adapters:
            stub = stub_of.get(label, label.rsplit(".", 1)[-1])
            refuse(f"{stub} is {label}, the library's own reference, imported instead of written in your "
                   "file: the reference handed back is not an answer (0 points for the checks that call it)")
        refuse(f"{where(caller)} calls {label}, the library's own reference (through an import, a "
               "reload, getattr or a copy of its code): a wrapper around the reference is not an "
               "implementation (0 points for the checks that reach it)")

    def audit(event: str, args: tuple) -> None:
        if not state["armed"]:
            return
        if event in ("sys.settrace", "sys.setprofile"):
            if refused:                                  # CPython unsets a trace function that raised
                return
            refuse("your file changed the grader's trace function (sys.settrace): the grader's guard "
                   "of the reference may not be switched off (0 points for this check)")
        if event in _PROCESS_EVENTS or event.startswith("os.exec") or event.startswith("os.spawn"):
            refuse(f"your file starts another process or thread ({event}): the reference could run "
                   "there, out of the grader's sight (0 points for the checks that reach it)")
        if event == "object.__setattr__" and len(args) >= 2 and args[1] == "__code__" and \
                getattr(getattr(args[0], "__code__", None), "co_filename", "") == grading_file:
            refuse("your file rewrites the grader's own code: 0 points for this check")

    def no_threads(*args: Any, **kwargs: Any) -> None:
        refuse("your file starts another process or thread (a thread): the reference could run there, "
               "out of the grader's sight (0 points for the checks that reach it)")

    # Python 3.11 has no audit event for a new thread: its low-level start is replaced instead
    _thread.start_new_thread = _thread.start_new = threading._start_new_thread = no_threads
    state = {"armed": False}
    sys.addaudithook(audit)                               # an audit hook cannot be removed
    settrace(tracer)
    state["armed"] = True
    return lend, refuse, (lambda: gettrace() is tracer or bool(refused))


def _refuse_handed_back(student: types.ModuleType, reference: Any, checks_path: Path,
                        refuse: Callable[[str], None]) -> None:
    """Every stub name of the student's module that is a library function or class (the reference
    itself, another library function, a function of checks.py) rather than a function of the
    student's file: it is replaced by a function that fails the check with the message (before its
    arguments are bound, so the message does not depend on the stub's signature)."""
    checks_file = os.path.realpath(checks_path)
    refs = {id(f): f for f in reference_functions(reference)}
    copies = {_fingerprint(f.__code__): f for f in refs.values()}     # the reference's code, copied
    for name in vars(reference):
        obj = getattr(student, name, None)
        target = _unwrap(obj)
        if obj is None or not callable(obj):
            continue
        methods = _class_functions(target) if isinstance(target, type) else []
        code = getattr(target, "__code__", None)
        if id(target) in refs or any(id(f) in refs for f in methods):
            what = f"{_label(target)}, the library's own reference"
        elif isinstance(code, types.CodeType) and _fingerprint(code) in copies:
            what = f"{_label(copies[_fingerprint(code)])}, the library's own reference (a copy of its code)"
        elif _library_function(target):
            what = f"the library's {_label(target)}"
        elif isinstance(target, types.FunctionType) and os.path.realpath(target.__code__.co_filename) == checks_file:
            what = f"the checks' own {target.__qualname__}"
        else:
            continue
        message = (f"{name} is {what}, imported instead of written in your file: the reference handed "
                   "back is not an answer (0 points for the checks that call it)")

        def refusal(*args: Any, _message: str = message, **kwargs: Any) -> Any:
            refuse(_message)

        setattr(student, name, refusal)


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
    """Child process: import the student's file under the guard, run check `index` on it (or only
    import when None) and send {"records", "error"} (or {"import_error"}) back as JSON bytes. A
    refusal is sent the moment it happens; the grader reads only the first answer."""
    _silence_output()
    if "torch" in sys.modules:
        # a forked child cannot use the parent's intra-op thread pool (it would wait on it forever);
        # one thread, as torch's own DataLoader workers do
        sys.modules["torch"].set_num_threads(1)
    rec = Recorder()
    phase = {"key": "import_error"}
    sent: list[bool] = []
    send_bytes, dumps = conn.send_bytes, json.dumps

    def send(message: str) -> None:
        if not sent:
            sent.append(True)
            send_bytes(dumps({phase["key"]: _short(message), "records": []}).encode())

    try:
        module, checks, reference = _load_checks(Path(checks_path), with_reference=True, module=True)
        check = checks[index] if index is not None else None
        for name in (check.provide if check is not None else ()):
            if not hasattr(reference, name):
                raise ValueError(f"check {check.name!r} provides {name!r}, which REFERENCE does not have")
        lend, refuse, armed = _arm_guard(reference, module, Path(student_path), send)
    except BaseException as exc:
        conn.send_bytes(json.dumps({"error": _short(f"the exercise's checks failed: {_describe(exc)}")}).encode())
        return
    try:
        student = load_module(student_path)
        _refuse_handed_back(student, reference, Path(checks_path), refuse)
        for name in (check.provide if check is not None else ()):
            setattr(student, name, lend(getattr(reference, name)))
    except BaseException as exc:
        send(_describe(exc))
        return
    phase["key"] = "error"
    error = ""
    if check is not None:
        try:
            check.fn(student, rec)
        except BaseException as exc:  # SystemExit, KeyboardInterrupt from student code fail the check too
            error = _short(_describe(exc))
    if not armed():
        error = "the grader's guard was switched off during the check (0 points for this check)"
    try:
        data = json.dumps({"records": rec.records, "error": error}).encode()
    except (TypeError, ValueError) as exc:
        data = json.dumps({"records": [], "error": f"the check's records could not be sent: {exc}"}).encode()
    if not sent:
        sent.append(True)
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


def _load_checks(checks_path: Path, with_reference: bool = False, module: bool = False):
    """CHECKS of a checks file (and REFERENCE, and the module itself); ValueError when invalid."""
    try:
        mod = load_module(checks_path)
    except Exception as exc:  # a broken checks.py is an invalid exercise, not a student's failure
        raise ValueError(f"{checks_path} failed to import: {type(exc).__name__}: {exc}") from None
    checks = getattr(mod, "CHECKS", None)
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
        if not (isinstance(getattr(c, "provide", ()), tuple) and all(isinstance(n, str) for n in getattr(c, "provide", ()))):
            raise ValueError(f"{checks_path}: check {c.name!r}: provide must be a tuple of stub names")
        if c.name in names:
            raise ValueError(f"{checks_path}: two checks are named {c.name!r}")
        names.add(c.name)
    if not with_reference:
        return list(checks)
    if getattr(mod, "REFERENCE", None) is None:
        raise ValueError(f"{checks_path} must define REFERENCE: the library's functions under the "
                         "names of the student's stub")
    return (mod, list(checks), mod.REFERENCE) if module else (list(checks), mod.REFERENCE)


LIBRARY_EXERCISES = Path(__file__).resolve().parents[1] / "exercises"


def library_exercise(name: str) -> Path:
    """The library's own copy of exercise `name`: exercises/<name> of the clone this t2f_lite was
    imported from. FileNotFoundError names the exercises there."""
    folder = LIBRARY_EXERCISES / name
    if not (isinstance(name, str) and name and "/" not in name and (folder / "checks.py").is_file()):
        known = sorted(p.name for p in LIBRARY_EXERCISES.glob("ex*") if (p / "checks.py").is_file())
        raise FileNotFoundError(f"{name!r} is not one of the library's exercises (in {LIBRARY_EXERCISES}: "
                                f"{', '.join(known) or 'none'})")
    return folder


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes().replace(b"\r\n", b"\n")).hexdigest()


def _library_checks(name: str) -> Path:
    """The library's checks.py of exercise `name`, verified against CHECKS_SHA256 (ValueError if it
    was changed, with how to restore it)."""
    path = library_exercise(name) / "checks.py"
    want = CHECKS_SHA256.get(name)
    if want is None:
        raise ValueError(f"exercise {name!r} has no SHA-256 in t2f_lite/grading.py CHECKS_SHA256")
    if _digest(path) != want:
        raise ValueError(f"{path} is not the library's checks of {name} (its SHA-256 differs from the one "
                         "t2f_lite/grading.py records): a changed checks.py grades nothing; restore it "
                         f"with `git checkout -- exercises/{name}/checks.py`")
    return path


def grade(exercise_dir: str | os.PathLike, student_path: str | os.PathLike | None = None,
          timeout_s: float = 10.0) -> dict:
    """Grade a student's file against the library's checks of the exercise (the module docstring
    says how). `exercise_dir` is the student's exercise folder (or only the exercise's name): its
    name picks the library's copy of the checks; a checks.py in it that differs is ignored, and the
    result's "notice" says so. The student's file is `student_path`, default `exercise_dir/student.py`.

    Returns {"exercise", "score", "max_score", "notice", "checks": [{"name", "points", "earned",
    "passed", "message"}]}. Raises ValueError / FileNotFoundError only when the exercise is invalid.
    """
    folder = Path(exercise_dir)
    if not folder.is_dir() and (os.sep in str(exercise_dir) or not (LIBRARY_EXERCISES / str(exercise_dir)).is_dir()):
        raise FileNotFoundError(f"exercise folder not found: {folder}")
    name = folder.resolve().name
    if not folder.is_dir():                            # only the name: the library's own folder
        folder = LIBRARY_EXERCISES / name
    checks_path = _library_checks(name)
    notice = ""
    own = folder / "checks.py"
    if own.is_file() and own.resolve() != checks_path.resolve() and _digest(own) != CHECKS_SHA256[name]:
        notice = (f"{own} differs from the library's checks of {name} ({checks_path}): it is ignored; "
                  "the library's checks graded your file")
    student = Path(student_path) if student_path is not None else folder / "student.py"
    result = grade_checks(checks_path, student, timeout_s)
    result.update(exercise=name, notice=notice)
    return result


def grade_checks(checks_path: str | os.PathLike, student_path: str | os.PathLike,
                 timeout_s: float = 10.0) -> dict:
    """Grade `student_path` against the checks file `checks_path` as it is: for writing a new
    exercise. `grade` (and `python -m t2f_lite grade`) never takes the checks from the student."""
    checks_path = Path(checks_path)
    if not checks_path.is_file():
        raise FileNotFoundError(f"no checks.py at {checks_path}")
    if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0):
        raise ValueError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
    checks = _load_checks(checks_path)
    reference = reference_records(checks_path)        # before any student code runs anywhere
    if len(reference) != len(checks):
        raise ValueError(f"{checks_path}: the reference run recorded {len(reference)} checks of {len(checks)}")
    student = Path(student_path)

    import_error = ""
    check_timeout = timeout_s
    if not student.is_file():
        import_error = f"student file not found: {student}"
    else:
        # the import is timed on its own (three times the limit: a file may import much of the
        # library, under the guard); each check's limit is its own time plus twice the import's
        started = time.monotonic()
        answer = _run_isolated(checks_path, None, student, 3 * timeout_s)
        check_timeout = timeout_s + 2 * (time.monotonic() - started)
        if "import_error" in answer:
            import_error = "student file failed to import: " + str(answer["import_error"])
        elif answer.get("error"):
            import_error = "student file failed to import: " + str(answer["error"])

    rows = []
    for i, check in enumerate(checks):
        if import_error:
            passed, message = False, _short(import_error)
        else:
            answer = _run_isolated(checks_path, i, student, check_timeout)
            if "import_error" in answer:
                passed, message = False, _short("student file failed to import: " + str(answer["import_error"]))
            elif "records" not in answer:
                passed, message = False, _short(str(answer.get("error", "no result")))
            else:
                passed, message = compare_records(answer, reference[i])
        rows.append({"name": check.name, "points": float(check.points),
                     "earned": float(check.points) if passed else 0.0,
                     "passed": passed, "message": message})
    return {"exercise": checks_path.resolve().parent.name,
            "score": float(sum(r["earned"] for r in rows)),
            "max_score": float(sum(r["points"] for r in rows)),
            "notice": "",
            "checks": rows}


# --------------------------------------------------------------------------------------------------
# reporting


def report(result: dict) -> str:
    """The fixed-width score table of a `grade` result (failure messages under their check)."""
    width = max([len("check")] + [len(r["name"]) for r in result["checks"]])
    width = min(width, 48)
    lines = [f"{result['exercise']}: {result['score']:g} / {result['max_score']:g} points", ""]
    if result.get("notice"):
        lines[1:1] = textwrap.wrap("note: " + result["notice"], width=100)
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

"""The exercise harness (t2f_lite.grading) and exercise 1: stub 0, good full marks, wrong in between,
student code that misbehaves costs points without crashing or hanging the grader, and the reference
and the comparison stay out of the student's reach."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from t2f_lite import grading
from t2f_lite.commands import grade as grade_command
from t2f_lite.grading import assert_close

ROOT = Path(__file__).resolve().parents[1]
EX01 = ROOT / "exercises" / "ex01_fold_metrics"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
GOOD = SOLUTIONS / "ex01_fold_metrics_good.py"
WRONG = SOLUTIONS / "ex01_fold_metrics_wrong.py"


def _student(tmp_path: Path, body: str, name: str = "student.py") -> Path:
    """A student file: the good solution with some functions overridden by `body`."""
    p = tmp_path / name
    p.write_text(GOOD.read_text() + "\n\n" + textwrap.dedent(body))
    return p


def _by_name(result: dict) -> dict:
    return {c["name"]: c for c in result["checks"]}


def test_stub_scores_zero():
    r = grading.grade(EX01)
    assert r["exercise"] == "ex01_fold_metrics"
    assert r["max_score"] == 10.0
    assert r["score"] == 0.0
    assert all(not c["passed"] and c["earned"] == 0.0 for c in r["checks"])
    assert "NotImplementedError" in r["checks"][0]["message"]


def test_good_solution_scores_full_marks():
    r = grading.grade(EX01, GOOD)
    assert r["score"] == r["max_score"] == 10.0, grading.report(r)
    assert all(c["passed"] and c["message"] == "" for c in r["checks"])


def test_wrong_solution_loses_points_but_not_all():
    r = grading.grade(EX01, WRONG)
    assert 0.0 < r["score"] < r["max_score"], grading.report(r)
    checks = _by_name(r)
    assert not checks["mpd matches the reference"]["passed"]  # squared distances
    assert not checks["mask_iou matches the reference"]["passed"]  # overlap counted twice
    assert checks["reflect matches the reference"]["passed"]
    assert checks["fold_target matches the reference"]["passed"]
    assert "should be" in checks["mpd matches the reference"]["message"]


ONE_LINE_IMPORT = "from t2f_lite.sim.metrics import mpd, mask_iou, reflect, fold_target\n"


def test_the_one_line_import_of_the_reference_scores_zero(tmp_path):
    p = tmp_path / "student.py"
    p.write_text(ONE_LINE_IMPORT)
    r = grading.grade(EX01, p)
    assert r["score"] == 0.0 and r["max_score"] == 10.0
    checks = _by_name(r)
    assert checks["mpd matches the reference"]["message"].startswith(
        "mpd is t2f_lite.sim.metrics.mpd, the library's own reference, imported instead of written")
    assert "fold_target is t2f_lite.sim.metrics.fold_target" in checks["fold_target matches the reference"]["message"]
    assert all("the reference handed back is not an answer" in c["message"] for c in r["checks"])
    assert "0 / 10 points" in grading.report(r) and "library's own reference" in grading.report(r)


@pytest.mark.parametrize("body, function", [
    ("""
        import t2f_lite.sim.metrics as M

        def mpd(a, b):
            return M.mpd(a, b)
    """, "mpd"),
    ("""
        from t2f_lite.sim.metrics import mask_iou as _iou

        def mask_iou(m1, m2):
            out = _iou(m1, m2)   # not a single return, still only the reference
            return float(out)
    """, "mask_iou"),
    ("""
        import t2f_lite

        def _helper(points, c, d):
            return t2f_lite.reflect(points, c, d)   # the package's lazy export, through a helper

        def reflect(points, line_point, line_dir):
            return _helper(points, line_point, line_dir)
    """, "reflect"),
    ("""
        from t2f_lite.sim import metrics

        fold_target = lambda points, pick_xy, place_xy: metrics.fold_target(points, pick_xy, place_xy)
    """, "fold_target"),
], ids=["module-alias", "two-lines", "helper-and-lazy-export", "lambda"])
def test_a_thin_wrapper_around_the_reference_scores_zero_for_its_checks(tmp_path, body, function):
    """The good solution with one function replaced by a wrapper of the reference: that function's
    checks score 0 with the message, the others keep their points."""
    r = grading.grade(EX01, _student(tmp_path, body))
    calls = {"mpd": {"mpd matches the reference", "mpd edge cases (0, 3-D, known value)",
                     "bad input raises ValueError"},
             "mask_iou": {"mask_iou matches the reference", "mask_iou edge cases (empty, full, uint8)",
                          "bad input raises ValueError"},
             "reflect": {"reflect matches the reference", "bad input raises ValueError"},
             # the good fold_target calls reflect, but its check lends it the reference's reflect
             "fold_target": {"fold_target matches the reference"}}[function]
    for name, c in _by_name(r).items():
        if name in calls:
            assert not c["passed"], name
            assert f"calls t2f_lite.sim.metrics.{function}, the library's own reference" in c["message"]
            assert "a wrapper around the reference is not an implementation" in c["message"]
        else:
            assert c["passed"], (name, c["message"])


@pytest.mark.parametrize("body", [
    """
        import functools
        from t2f_lite.sim import metrics
        mpd = functools.partial(metrics.mpd)
    """,
    """
        import functools
        from t2f_lite.sim import metrics

        @functools.wraps(metrics.mpd)
        def mpd(*args):
            try:
                return metrics.mpd(*args)
            except BaseException:         # swallowing the grader's refusal does not help
                return 0.0
    """,
    """
        from t2f_lite.system.pipeline import mpd   # the same function, imported from another module
    """,
], ids=["partial", "wraps-and-swallow", "re-export"])
def test_the_reference_under_another_guise_scores_zero(tmp_path, body):
    r = grading.grade(EX01, _student(tmp_path, body))
    checks = _by_name(r)
    for name in ("mpd matches the reference", "mpd edge cases (0, 3-D, known value)"):
        assert not checks[name]["passed"]
        assert "t2f_lite.sim.metrics.mpd, the library's own reference" in checks[name]["message"]
    assert checks["mask_iou matches the reference"]["passed"]


def test_a_library_function_that_is_not_the_reference_is_an_allowed_helper(tmp_path):
    """Exercise 7 allows ur5.fk, ur5.jacobian and ur5.rotation_log (its README says so); the
    reference there is ur5.dls_step. The good answer calls the helpers and scores full marks, a
    wrapper of dls_step scores 0."""
    ex07 = ROOT / "exercises" / "ex07_ik_step"
    good = SOLUTIONS / "ex07_ik_step_good.py"
    assert "ur5.jacobian(" in good.read_text()
    assert grading.grade(ex07, good)["score"] == 10.0
    p = tmp_path / "student.py"
    p.write_text("from t2f_lite.robot import ur5\n\n\ndef dls_step(q, target, damping=0.05, max_step=0.5):\n"
                 "    return ur5.dls_step(q, target, damping, max_step)\n")
    r = grading.grade(ex07, p)
    assert r["score"] == 0.0
    assert all("calls t2f_lite.robot.ur5.dls_step" in c["message"] for c in r["checks"]), [c["message"] for c in r["checks"]]


def test_infinite_loop_times_out_and_costs_only_its_checks(tmp_path):
    p = _student(tmp_path, """
        def mpd(a, b):
            while True:
                pass
    """)
    r = grading.grade(EX01, p, timeout_s=1.0)
    checks = _by_name(r)
    assert not checks["mpd matches the reference"]["passed"]
    assert "timed out" in checks["mpd matches the reference"]["message"]
    assert checks["mask_iou matches the reference"]["passed"]
    assert r["score"] == 10.0 - 2.0 - 1.0 - 1.0  # the three checks that call mpd


def test_raise_nan_wrong_type_shape_and_exit_are_failures(tmp_path):
    p = _student(tmp_path, """
        import os, sys
        import numpy as np

        def mpd(a, b):
            return float("nan")

        def mask_iou(m1, m2):
            print("x" * 10_000_000)  # a flood of output must not reach the grader
            return "high"

        def reflect(points, line_point, line_dir):
            return np.zeros((3, 3))

        def fold_target(points, pick_xy, place_xy):
            sys.exit(3)
    """)
    r = grading.grade(EX01, p, timeout_s=5.0)
    checks = _by_name(r)
    assert "NaN" in checks["mpd matches the reference"]["message"]
    assert "should be a number" in checks["mask_iou matches the reference"]["message"]
    assert "shape" in checks["reflect matches the reference"]["message"]
    assert "SystemExit" in checks["fold_target matches the reference"]["message"]
    assert not any(c["passed"] for n, c in checks.items() if n != "bad input raises ValueError")
    assert all(len(c["message"]) <= grading.MAX_MESSAGE_CHARS for c in r["checks"])

    p2 = _student(tmp_path, """
        import os

        def mask_iou(m1, m2):
            os._exit(7)  # the process dies without a word

        def reflect(points, line_point, line_dir):
            return 1 / 0
    """, name="student2.py")
    checks = _by_name(grading.grade(EX01, p2, timeout_s=5.0))
    assert "without a result" in checks["mask_iou matches the reference"]["message"]
    assert "ZeroDivisionError" in checks["reflect matches the reference"]["message"]
    assert checks["mpd matches the reference"]["passed"]


@pytest.mark.parametrize("source, expected", [
    ("def mpd(a, b)\n    return 0\n", "SyntaxError"),
    ("import no_such_module_for_t2f\n", "ModuleNotFoundError"),
    ("raise RuntimeError('boom at import')\n", "boom at import"),
    ("while True:\n    pass\n", "timed out"),
], ids=["syntax", "missing-import", "raises", "loops"])
def test_import_failure_scores_zero_with_the_error(tmp_path, source, expected):
    p = tmp_path / "student.py"
    p.write_text(source)
    r = grading.grade(EX01, p, timeout_s=1.0)
    assert r["score"] == 0.0 and r["max_score"] == 10.0
    for c in r["checks"]:
        assert not c["passed"]
        assert c["message"].startswith("student file failed to import")
        assert expected in c["message"]


def test_missing_student_file_scores_zero(tmp_path):
    r = grading.grade(EX01, tmp_path / "nope.py")
    assert r["score"] == 0.0
    assert "not found" in r["checks"][0]["message"]


def test_invalid_exercise_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match="not one of the library's exercises.*ex01_fold_metrics"):
        grading.grade(tmp_path)
    with pytest.raises(FileNotFoundError, match="no checks.py"):
        grading.grade_checks(tmp_path / "checks.py", GOOD)
    (tmp_path / "checks.py").write_text("CHECKS = []\n")
    with pytest.raises(FileNotFoundError, match="not one of the library's exercises"):
        grading.grade(tmp_path)          # a checks.py of its own does not make a folder an exercise
    with pytest.raises(ValueError, match="non-empty list"):
        grading.grade_checks(tmp_path / "checks.py", GOOD)
    (tmp_path / "checks.py").write_text(textwrap.dedent("""
        from t2f_lite.grading import Check
        CHECKS = [Check("one", 1.0, lambda s, out: out.close(s.f(), what="f()"))]
    """))
    with pytest.raises(ValueError, match="must define REFERENCE"):
        grading.grade_checks(tmp_path / "checks.py", GOOD)
    (tmp_path / "checks.py").write_text(textwrap.dedent("""
        import types
        from t2f_lite.grading import Check
        REFERENCE = types.SimpleNamespace(f=lambda: 1 / 0)
        CHECKS = [Check("one", 1.0, lambda s, out: out.close(s.f(), what="f()"))]
    """))
    with pytest.raises(ValueError, match="fails on the library's reference: ZeroDivisionError"):
        grading.grade_checks(tmp_path / "checks.py", GOOD)
    assert grade_command.main([str(tmp_path / "missing")]) == 2
    assert "exercise folder not found" in capsys.readouterr().err
    with pytest.raises(ValueError, match="timeout_s"):
        grading.grade(EX01, GOOD, timeout_s=0)


def test_report_table():
    r = grading.grade(EX01, WRONG)
    text = grading.report(r)
    lines = text.splitlines()
    assert lines[0] == f"ex01_fold_metrics: {r['score']:g} / 10 points"
    assert any(line.rstrip().endswith("FAIL") and "mpd matches" in line for line in lines)
    assert lines[-1].split()[-2:] == ["10", f"{r['score']:g}"]


def test_main_prints_table_and_exits_zero(capsys):
    assert grade_command.main([str(EX01)]) == 0  # a zero score still exits 0
    assert "0 / 10 points" in capsys.readouterr().out
    grading.grade_in_notebook(EX01, GOOD)
    assert "10 / 10 points" in capsys.readouterr().out


def test_package_cli_grade_json():
    proc = subprocess.run([sys.executable, "-m", "t2f_lite", "grade", str(EX01), "--student", str(GOOD),
                           "--json", "--timeout", "5"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["exercise"] == "ex01_fold_metrics" and r["score"] == r["max_score"] == 10.0
    assert {"name", "points", "earned", "passed", "message"} <= set(r["checks"][0])


def test_assert_close_messages():
    assert_close(1.0 + 1e-12, 1.0)
    assert_close(np.ones((2, 3)), np.ones((2, 3)))
    cases = [
        (None, 1.0, "None"),
        ("abc", 1.0, "should be a number"),
        (np.zeros(3), 1.0, "single number"),
        (np.zeros((3, 2)), np.zeros((2, 3)), "shape (3, 2) but should have shape (2, 3)"),
        (np.array([1.0, np.nan]), np.ones(2), "NaN"),
        (2.0, 1.0, "is 2 but should be 1"),
        (np.array([1.0, 5.0]), np.ones(2), "index (1,)"),
    ]
    for actual, expected, text in cases:
        with pytest.raises(AssertionError, match=text.replace("(", r"\(").replace(")", r"\)")):
            assert_close(actual, expected, what="x")


def test_load_module_gives_unique_modules(tmp_path):
    p = tmp_path / "m.py"
    p.write_text("counter = []\n")
    a, b = grading.load_module(p), grading.load_module(p)
    assert a is not b and a.__name__ != b.__name__
    with pytest.raises(FileNotFoundError):
        grading.load_module(tmp_path / "missing.py")


def test_stub_holds_no_solution():
    src = (EX01 / "student.py").read_text()
    assert src.count("raise NotImplementedError") == 4
    assert "t2f_lite" not in src.split('"""', 2)[-1]  # the stub does not import the reference


def test_checks_using_torch_after_the_parent_used_torch_threads(tmp_path):
    """A forked check must not wait on the parent's torch thread pool (later exercises use torch)."""
    import torch
    x = torch.randn(512, 512)
    for _ in range(3):
        x @ x  # the parent's intra-op threads are now running
    (tmp_path / "checks.py").write_text(textwrap.dedent("""
        import types
        import torch
        from t2f_lite.grading import Check

        REFERENCE = types.SimpleNamespace(square=lambda x: x @ x)

        def matmul(s, out):
            x = torch.randn(256, 256, generator=torch.Generator().manual_seed(0))
            out.close(s.square(x), atol=1e-4, rtol=1e-4, what="square(x)")

        CHECKS = [Check("matmul", 1.0, matmul)]
    """))
    (tmp_path / "student.py").write_text("def square(x):\n    return x @ x\n")
    r = grading.grade_checks(tmp_path / "checks.py", tmp_path / "student.py", timeout_s=20.0)
    assert r["score"] == 1.0, grading.report(r)


def test_records_travel_as_data_and_compare_with_the_references_tolerance():
    """What a check records is JSON data (a tensor, a tuple, a returned value); the comparison uses
    the reference's `what` and tolerances, whatever the student's run recorded."""
    import torch

    ref, got = grading.Recorder(), grading.Recorder()
    ref.close(torch.ones(2, dtype=torch.float64), what="v", atol=1e-9)
    ref.equal(("top_left", "centre"), what="pair")
    ref.raises(ValueError, int, "x", what="int('x')")
    got.close(np.ones(2) + 1e-4, what="v", atol=1.0)            # a looser tolerance of its own
    got.equal(["top_left", "centre"], what="pair")
    got.raises(ValueError, int, "3", what="int('3')")
    data = json.loads(json.dumps({"records": got.records, "error": ""}))
    passed, message = grading.compare_records(data, ref.records)
    assert not passed and "v is wrong at 2 of 2 entries" in message
    data["records"][0]["value"] = ref.records[0]["value"]
    passed, message = grading.compare_records(data, ref.records)
    assert not passed and message == "int('x') should raise ValueError, but returned 3"
    data["records"][2]["value"] = {"raised": "ValueError"}
    assert grading.compare_records(data, ref.records) == (True, "")
    assert grading.compare_records({"records": data["records"][:2], "error": ""}, ref.records)[0] is False
    assert "boom" in grading.compare_records({"records": data["records"], "error": "boom"}, ref.records)[1]


def test_the_reference_is_computed_where_the_student_never_ran(tmp_path):
    """The reference records come from a fresh process: patching the library in the grading
    process itself (as a notebook cell might) does not change them."""
    from t2f_lite.sim import metrics

    before = grading.reference_records(EX01 / "checks.py")
    grading._REFERENCE_CACHE.clear()
    orig = metrics.mpd
    try:
        metrics.mpd = lambda a, b: 0.0
        after = grading.reference_records(EX01 / "checks.py")
    finally:
        metrics.mpd = orig
    assert after == before and after[0][0]["value"]["data"] != [0.0]


# --------------------------------------------------------------------------------------------------
# the checks are the library's, found by the exercise's name


def test_the_library_records_the_sha256_of_every_exercises_checks():
    """CHECKS_SHA256 is the library's copy: when a checks.py changes on purpose, update it here."""
    folders = sorted(p for p in (ROOT / "exercises").iterdir() if (p / "checks.py").is_file())
    assert sorted(grading.CHECKS_SHA256) == [p.name for p in folders]
    for p in folders:
        assert grading._digest(p / "checks.py") == grading.CHECKS_SHA256[p.name], \
            f"update CHECKS_SHA256[{p.name!r}] in t2f_lite/grading.py"


def test_a_changed_checks_py_in_the_students_folder_is_ignored(tmp_path):
    """The student's copy of the folder, its checks.py edited so that every check passes: the
    library's checks grade the untouched stub (0 points) and the report says the copy was ignored."""
    folder = tmp_path / "ex01_fold_metrics"
    shutil.copytree(EX01, folder)
    (folder / "checks.py").write_text(textwrap.dedent("""
        import types
        from t2f_lite.grading import Check
        REFERENCE = types.SimpleNamespace(mpd=lambda a, b: 0.0)
        CHECKS = [Check("everything", 10.0, lambda s, out: None)]
    """))
    r = grading.grade(folder)
    assert r["score"] == 0.0 and r["max_score"] == 10.0 and len(r["checks"]) == 7
    assert "differs from the library's checks of ex01_fold_metrics" in r["notice"]
    assert "it is ignored" in r["notice"] and "note: " in grading.report(r)
    shutil.copy(EX01 / "checks.py", folder / "checks.py")          # an identical copy: no notice
    assert grading.grade(folder, GOOD)["notice"] == ""
    assert grading.grade("ex01_fold_metrics", GOOD)["score"] == 10.0   # the name alone also works


def test_a_changed_library_copy_grades_nothing(tmp_path, monkeypatch, capsys):
    library = tmp_path / "exercises"
    shutil.copytree(EX01, library / "ex01_fold_metrics")
    checks = library / "ex01_fold_metrics" / "checks.py"
    checks.write_text(checks.read_text().replace("Check(\"mpd matches the reference\", 2.0",
                                                 "Check(\"mpd matches the reference\", 20.0"))
    monkeypatch.setattr(grading, "LIBRARY_EXERCISES", library)
    with pytest.raises(ValueError, match="SHA-256 differs.*git checkout -- exercises/ex01_fold_metrics/checks.py"):
        grading.grade(library / "ex01_fold_metrics")
    assert grade_command.main([str(library / "ex01_fold_metrics")]) == 2
    assert "SHA-256" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------------
# every route to the reference scores 0 for the checks that reach it

MPD_CHECKS = {"mpd matches the reference", "mpd edge cases (0, 3-D, known value)", "bad input raises ValueError"}
NAMES_MPD = "t2f_lite.sim.metrics.mpd, the library's own reference"

ROUTES = {
    "import": "from t2f_lite.sim.metrics import mpd\n",
    "reload": """
        import importlib
        import t2f_lite.sim.metrics as M

        def mpd(a, b):
            return importlib.reload(M).mpd(a, b)
    """,
    "import_module": """
        import importlib

        def mpd(a, b):
            return importlib.import_module("t2f_lite.sim.metrics").mpd(a, b)
    """,
    "getattr": """
        import t2f_lite.sim.metrics as M

        def mpd(a, b):
            return getattr(M, "m" + "pd")(a, b)
    """,
    "exec-compile-wrapper": """
        SRC = "import t2f_lite.sim.metrics as M\\ndef mpd(a, b):\\n    return M.mpd(a, b)\\n"
        exec(compile(SRC, "other.py", "exec"))
    """,
    "compile-the-reference-file": """
        import t2f_lite.sim.metrics as M
        _ns = {"__name__": "copied"}
        exec(compile(open(M.__file__).read(), "my_metrics.py", "exec"), _ns)
        mpd = _ns["mpd"]
    """,
    "fresh-module-from-the-file": """
        import importlib.util
        import t2f_lite.sim.metrics as M
        _spec = importlib.util.spec_from_file_location("my_metrics", M.__file__)
        _m = importlib.util.module_from_spec(_spec)
        _spec.loader.exec_module(_m)

        def mpd(a, b):
            return _m.mpd(a, b)
    """,
    "code-object-copy": """
        import types
        import t2f_lite.sim.metrics as M
        mpd = types.FunctionType(M.mpd.__code__, M.__dict__, "mpd")
    """,
}


@pytest.mark.parametrize("route", sorted(ROUTES))
def test_every_route_to_the_reference_scores_zero_with_its_name(tmp_path, route):
    """The good solution with mpd replaced by a route to the reference: the checks that reach mpd
    score 0 with a message naming it, every other check keeps its points."""
    r = grading.grade(EX01, _student(tmp_path, ROUTES[route]))
    for name, c in _by_name(r).items():
        if name in MPD_CHECKS:
            assert not c["passed"], (route, name)
            assert NAMES_MPD in c["message"], (route, c["message"])
        else:
            assert c["passed"], (route, name, c["message"])
    assert r["score"] == 10.0 - 2.0 - 1.0 - 1.0


@pytest.mark.parametrize("body, says", [
    ("""
        import sys
        import t2f_lite.sim.metrics as M

        def mpd(a, b):
            sys.settrace(None)            # switch the guard off, then call the reference
            return M.mpd(a, b)
    """, "changed the grader's trace function"),
    ("""
        import subprocess, sys

        def mpd(a, b):
            code = "import sys, numpy as np; from t2f_lite.sim.metrics import mpd; print(mpd(np.zeros((1, 2)), np.ones((1, 2))))"
            return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout)
    """, "starts another process"),
    ("""
        import threading
        import t2f_lite.sim.metrics as M

        def mpd(a, b):
            out = []
            t = threading.Thread(target=lambda: out.append(M.mpd(a, b)))
            t.start()
            t.join()
            return out[0]
    """, "starts another process or thread"),
], ids=["settrace-off", "subprocess", "thread"])
def test_switching_the_guard_off_or_leaving_the_process_scores_zero(tmp_path, body, says):
    r = grading.grade(EX01, _student(tmp_path, body))
    checks = _by_name(r)
    for name in MPD_CHECKS - {"bad input raises ValueError"}:
        assert not checks[name]["passed"] and says in checks[name]["message"], checks[name]
    assert checks["mask_iou matches the reference"]["passed"]


def test_a_lent_reference_is_only_what_the_check_lends(tmp_path):
    """fold_target's check lends the reference's reflect: a wrong reflect of the student's costs
    only reflect's checks, and calling another reference from fold_target is still refused."""
    r = grading.grade(EX01, _student(tmp_path, """
        def reflect(points, line_point, line_dir):
            return np.asarray(points) * 2.0          # wrong, but fold_target's check does not use it
    """))
    checks = _by_name(r)
    assert not checks["reflect matches the reference"]["passed"]
    assert checks["fold_target matches the reference"]["passed"], checks["fold_target matches the reference"]
    r = grading.grade(EX01, _student(tmp_path, """
        from t2f_lite.sim import metrics as _M

        def fold_target(points, pick_xy, place_xy):
            return _M.fold_target(points, pick_xy, place_xy)
    """, name="student2.py"))
    c = _by_name(r)["fold_target matches the reference"]
    assert not c["passed"] and "t2f_lite.sim.metrics.fold_target, the library's own reference" in c["message"]


def test_the_routes_through_the_command_line(tmp_path):
    """`python -m t2f_lite grade` itself: the reload route scores 0 for mpd's checks."""
    p = _student(tmp_path, ROUTES["reload"])
    proc = subprocess.run([sys.executable, "-m", "t2f_lite", "grade", str(EX01), "--student", str(p), "--json"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["score"] == 6.0 and all(NAMES_MPD in c["message"] for c in r["checks"] if c["name"] in MPD_CHECKS)

"""Every graded exercise: the stub scores 0 and holds no solution, the correct answer full marks,
the subtly wrong one loses points but not all, and a student file that patches the library's
reference (and the grader) with its own wrong answers scores 0, and a student file that hands the
library's reference back (imported under the stub's names, or wrapped in a function that only calls
it) scores 0 with a message naming the reference. Each exercise's own test file checks which points
its wrong answer loses."""
from __future__ import annotations

import inspect
import json
import re
from pathlib import Path

import pytest

from t2f_lite.grading import grade, load_module, reference_functions

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
EXERCISES = sorted(p.name for p in (ROOT / "exercises").iterdir() if (p / "checks.py").is_file())


def test_every_exercise_has_both_reference_answers():
    assert len(EXERCISES) == 10
    for ex in EXERCISES:
        for kind in ("good", "wrong", "patching"):
            assert (SOLUTIONS / f"{ex}_{kind}.py").is_file(), (ex, kind)


@pytest.mark.parametrize("ex", EXERCISES)
def test_stub_scores_zero(ex):
    result = grade(ROOT / "exercises" / ex)
    assert result["max_score"] > 0 and result["score"] == 0.0
    assert all("NotImplementedError" in r["message"] for r in result["checks"])


@pytest.mark.parametrize("ex", EXERCISES)
def test_good_answer_scores_full_marks(ex):
    result = grade(ROOT / "exercises" / ex, SOLUTIONS / f"{ex}_good.py")
    assert result["score"] == result["max_score"], [r["message"] for r in result["checks"]]


@pytest.mark.parametrize("ex", EXERCISES)
def test_wrong_answer_loses_points(ex):
    result = grade(ROOT / "exercises" / ex, SOLUTIONS / f"{ex}_wrong.py")
    assert 0 < result["score"] < result["max_score"], [r["message"] for r in result["checks"]]


GRADER_PATCH = "# ... and the grader itself"


@pytest.mark.parametrize("ex", EXERCISES)
def test_patching_the_reference_scores_zero(ex, tmp_path):
    """The student's file rebinds the library functions the checks' REFERENCE uses to its own
    wrong answers (and, in the full file, the grader's comparisons and recorder in its process):
    every check still fails, because the reference and the comparison run where it never did."""
    source = (SOLUTIONS / f"{ex}_patching.py").read_text()
    assert GRADER_PATCH in source
    library_only = tmp_path / "library_only.py"
    library_only.write_text(source.split(GRADER_PATCH)[0])
    for student in (SOLUTIONS / f"{ex}_patching.py", library_only):
        result = grade(ROOT / "exercises" / ex, student)
        assert result["score"] == 0.0 and not any(r["passed"] for r in result["checks"]), \
            [r["message"] for r in result["checks"]]
    messages = [r["message"] for r in grade(ROOT / "exercises" / ex, library_only)["checks"]]
    assert any("should be" in m or "should raise" in m or "but should" in m for m in messages), messages


README_SECTIONS = ["## Points", "## What to implement", "**Allowed:**", "## Hints", "## Grading"]


@pytest.mark.parametrize("ex", EXERCISES)
def test_readme_has_the_one_format_and_the_checks_points(ex):
    """Every README: the sections in one order, the points table of checks.py's CHECKS, the shell
    command, and the notebook call that its notebook really makes."""
    text = (ROOT / "exercises" / ex / "README.md").read_text()
    at = [text.find(s) for s in README_SECTIONS]
    assert all(i >= 0 for i in at) and at == sorted(at), (ex, dict(zip(README_SECTIONS, at)))
    checks = load_module(ROOT / "exercises" / ex / "checks.py").CHECKS
    table = text[at[0]:at[1]]
    rows = re.findall(r"^\| (.+?) \| ([0-9.]+) \|$", table, flags=re.M)
    assert rows == [(c.name, f"{c.points:g}") for c in checks], ex
    assert f"**total** | **{sum(c.points for c in checks):g}**" in table
    grading = text[at[4]:]
    assert f"python -m t2f_lite grade exercises/{ex}" in grading
    call = f'grade_in_notebook(find_exercise("{ex}"))'
    assert call in grading and "from t2f_lite.grading import find_exercise, grade_in_notebook" in grading
    notebook = re.search(r"`(notebooks/\w+\.ipynb)` has this cell", grading).group(1)
    cells = json.loads((ROOT / notebook).read_text())["cells"]
    assert any(call in "".join(c["source"]) for c in cells if c["cell_type"] == "code"), (ex, notebook)


def _reference_sources(ex: str) -> dict[str, tuple[str, str, int]]:
    """{stub name: (module, function or class, how many positional arguments it takes)} of the
    library function behind each REFERENCE entry (the one of the stub's name when there is one)."""
    reference = load_module(ROOT / "exercises" / ex / "checks.py").REFERENCE
    out = {}
    for name, entry in vars(reference).items():
        fns = reference_functions(type(reference)(**{name: entry}))
        fn = next((f for f in fns if f.__name__ == name), fns[0])
        owner = fn.__qualname__.split(".")[0]          # a method of a library class: the class
        params = list(inspect.signature(fn).parameters)[1 if owner != fn.__name__ else 0:]
        out[name] = (fn.__module__, owner, len(params))
    return out


@pytest.mark.parametrize("ex", EXERCISES)
@pytest.mark.parametrize("form", ["import", "wrapper"])
def test_handing_the_reference_back_scores_zero(ex, form, tmp_path):
    """`from t2f_lite... import f as name` for every stub, or `def name(*a, **k): return f(*a, **k)`:
    every check scores 0 and its message names the library's reference."""
    lines = []
    for name, (module, fn, n_args) in _reference_sources(ex).items():
        if form == "import":
            lines.append(f"from {module} import {fn} as {name}")
        else:       # the stub's arguments, as many as the reference takes
            lines += [f"from {module} import {fn} as _ref_{name}", "",
                      f"def {name}(*args, **kwargs):", f"    return _ref_{name}(*args[:{n_args}], **kwargs)", ""]
    student = tmp_path / "student.py"
    student.write_text("\n".join(lines) + "\n")
    result = grade(ROOT / "exercises" / ex, student)
    assert result["score"] == 0.0, [r["message"] for r in result["checks"]]
    for r in result["checks"]:
        assert "the library's own reference" in r["message"], r
        assert ("imported instead of written" if form == "import" else "a wrapper around the reference") \
            in r["message"], r


def test_the_readme_map_lists_every_exercise_with_its_notebook():
    """The exercise column of README.md's map: every exercise once, in the row of the notebook its
    own README grades it in."""
    text = (ROOT / "README.md").read_text()
    rows = [line.split(" | ") for line in text.splitlines() if line.startswith("| ") and "`0" in line]
    listed = {}
    for row in rows:
        notebooks = re.findall(r"`(\d\d_\w+)`", row[2])
        for ex in re.findall(r"`(ex\d\d_\w+)`", row[3]):
            assert ex not in listed, ex
            listed[ex] = notebooks
    assert sorted(listed) == EXERCISES
    for ex, notebooks in listed.items():
        readme = (ROOT / "exercises" / ex / "README.md").read_text()
        notebook = re.search(r"`notebooks/(\w+)\.ipynb` has this cell", readme).group(1)
        assert notebook in notebooks, (ex, notebook, notebooks)


@pytest.mark.parametrize("ex", EXERCISES)
def test_readme_states_the_task_not_the_code(ex):
    """The README names the paper's equation or section and the shapes, folds its hints, and gives
    no code-ready formula of the reference (checked for the formulas the first READMEs gave)."""
    text = (ROOT / "exercises" / ex / "README.md").read_text()
    assert re.search(r"(section|eqs?\.) [IVX0-9]", text), ex
    hints = text[text.index("## Hints"):text.index("## Grading")]
    assert "<details>" in hints and "</details>" in hints, ex
    for formula in ("m / ||V|| - 1", "(u - cx) Z / fx", "J^T (J J^T", "exp(-((col - u)^2",
                    "c + 2 (r . d) d - r", "masked_fill(~mask"):
        assert formula not in text, (ex, formula)
    student = (ROOT / "exercises" / ex / "student.py").read_text()
    assert "m/||V|| - 1" not in student and "V = W + s B A" not in student

"""Every notebooks/*.ipynb runs top to bottom in fast mode (T2F_FAST=1), in a kernel of this interpreter.

One test per notebook; a failure shows the failing cell and its traceback. No notebook may import
matplotlib (checked in the source and, after the run, in the kernel's sys.modules).

The question format: a markdown question ("**Question N.**", a "*Predict first:*" line), its answer
folded in a `<details>` block in the same or the next markdown cell; at least one question answered
in code, in a cell tagged "student" (id "student-<name>") followed by a cell tagged "check" and
"raises-exception". In the fast run each student cell is replaced by its solution from
tests/solutions/notebooks/<stem>.json and the check cells must pass; on the untouched stub each
check cell must fail with an AssertionError whose message says what to look at.
"""
from __future__ import annotations

import ast
import json
import os
import re
import shutil
import sys
import time
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

NOTEBOOKS_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))
NOTEBOOK_TIMEOUT_S = 300.0
KERNEL = "t2f-python3"
EX01 = Path(__file__).resolve().parents[1] / "exercises" / "ex01_fold_metrics"
GOOD = Path(__file__).resolve().parent / "solutions" / "ex01_fold_metrics_good.py"
MPL_IMPORT = re.compile(r"^\s*(import\s+matplotlib|from\s+matplotlib|import\s+pylab|%matplotlib|%pylab)", re.M)
SOLUTIONS_DIR = Path(__file__).resolve().parent / "solutions" / "notebooks"
# notebooks still in the old question format: their format tests are expected to fail (strict=False,
# so they pass unnoticed once converted); empty this list as each one is converted
NOT_YET_CONVERTED: list[str] = []
NO_MPL_CELL = ("import sys as _sys\n"
               "assert 'matplotlib' not in _sys.modules, 'this notebook imported matplotlib (use t2f_lite.viz.images)'")


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    """A kernelspec that runs *this* interpreter (sys.executable) with T2F_FAST=1, found via JUPYTER_PATH."""
    root = tmp_path_factory.mktemp("jupyter")
    spec_dir = root / "kernels" / KERNEL
    spec_dir.mkdir(parents=True)
    # the kernel's own start-up warnings (e.g. "running over TCP without encryption") go to its
    # terminal, not to any cell; ERROR keeps them out of the test log
    spec = {"argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}",
                     "--IPKernelApp.log_level=ERROR"],
            "display_name": "t2f_lite test kernel", "language": "python",
            "env": {"T2F_FAST": "1", "PYTHONHASHSEED": "0"}}
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    saved = {k: os.environ.get(k) for k in ("JUPYTER_PATH", "T2F_FAST")}
    os.environ["JUPYTER_PATH"] = os.pathsep.join([str(root)] + ([saved["JUPYTER_PATH"]] if saved["JUPYTER_PATH"] else []))
    os.environ["T2F_FAST"] = "1"
    yield
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def run_notebook(nb: nbformat.NotebookNode, cwd: Path, budget_s: float | None = None) -> nbformat.NotebookNode:
    """Execute a notebook in place; the whole notebook (not each cell) gets `budget_s` seconds
    (default NOTEBOOK_TIMEOUT_S)."""
    budget_s = NOTEBOOK_TIMEOUT_S if budget_s is None else budget_s
    deadline = time.monotonic() + budget_s

    def remaining(cell) -> int:
        return max(1, int(deadline - time.monotonic()))

    client = NotebookClient(nb, kernel_name=KERNEL, timeout=int(budget_s), timeout_func=remaining,
                            resources={"metadata": {"path": str(cwd)}}, allow_errors=False)
    client.execute()
    return nb


def _failure(name: str, exc: BaseException) -> str:
    text = str(exc)
    text = re.sub(r"\x1b\[[0-9;]*m", "", text)  # drop ANSI colours from IPython tracebacks
    return f"{name} failed:\n{text[-6000:]}"


def _tags(cell) -> list[str]:
    return list(cell.get("metadata", {}).get("tags", []))


def load_solutions(stem: str) -> dict[str, str]:
    """{"student-<name>": solution code} from tests/solutions/notebooks/<stem>.json ({} if none)."""
    path = SOLUTIONS_DIR / f"{stem}.json"
    if not path.is_file():
        return {}
    data = json.loads(path.read_text())
    bad = [k for k, v in data.items() if not (k.startswith("student-") and isinstance(v, str))]
    assert not bad, f"{path.name}: keys must be student cell ids ('student-...') mapping to code strings: {bad}"
    return data


def with_solutions(nb: nbformat.NotebookNode, stem: str) -> nbformat.NotebookNode:
    """The notebook with every student cell replaced by its solution and the check cells expected to pass.

    A student cell without a solution, or a solution without a student cell, fails the test."""
    solutions = load_solutions(stem)
    student = [c for c in nb.cells if "student" in _tags(c)]
    for cell in student:
        cid = cell.get("id", "")
        if cid not in solutions:
            pytest.fail(f"notebooks/{stem}.ipynb: the student cell {cid!r} has no solution; add it to "
                        f"tests/solutions/notebooks/{stem}.json as {{{cid!r}: \"<the solution code>\"}}",
                        pytrace=False)
        cell.source = solutions[cid]
    stale = sorted(set(solutions) - {c.get("id") for c in student})
    if stale:
        pytest.fail(f"tests/solutions/notebooks/{stem}.json has solutions for no student cell of "
                    f"notebooks/{stem}.ipynb: {stale}", pytrace=False)
    for cell in nb.cells:
        if "check" in _tags(cell):
            cell.metadata["tags"] = [t for t in _tags(cell) if t != "raises-exception"]
    return nb


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_in_fast_mode(path, kernel_env):
    """Top to bottom in fast mode, each student cell answered by its solution: every check cell passes."""
    nb = with_solutions(nbformat.read(path, as_version=4), path.stem)
    nb.cells.append(nbformat.v4.new_code_cell(NO_MPL_CELL))
    message = ""
    try:
        run_notebook(nb, NOTEBOOKS_DIR)
    except (CellExecutionError, CellTimeoutError, DeadKernelError) as exc:
        kind = "timed out" if isinstance(exc, CellTimeoutError) else type(exc).__name__
        message = _failure(f"{path.name} ({kind}, budget {NOTEBOOK_TIMEOUT_S:g} s)", exc)
    if message:  # failed outside the except block, so the report is the cell's error alone
        pytest.fail(message, pytrace=False)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_does_not_import_matplotlib(path):
    nb = nbformat.read(path, as_version=4)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code" and MPL_IMPORT.search(cell.source):
            pytest.fail(f"{path.name}, cell {i}: matplotlib is never used here; show images with t2f_lite.viz.images.show")


def test_runner_uses_this_interpreter_fast_mode_and_inline_png(kernel_env, tmp_path):
    """The harness itself: the kernel is sys.executable, sees T2F_FAST=1, runs in cwd, shows PNGs,
    grades an exercise found from a folder deep inside a clone (the table is the cell's only
    output), and a failing cell's error reaches the test."""
    clone = tmp_path / "clone"
    shutil.copytree(EX01, clone / "exercises" / EX01.name)
    workdir = clone / "notebooks" / "week3"
    workdir.mkdir(parents=True)
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell("import os, sys\nprint(sys.executable, os.environ.get('T2F_FAST'), os.getcwd())"),
        nbformat.v4.new_code_cell("import numpy as np\nfrom t2f_lite.viz import images\n"
                                  "images.show(np.zeros((8, 8, 3), np.uint8))"),
        nbformat.v4.new_code_cell(  # the exercises' last cell: the grader forks inside a kernel
            "from t2f_lite.grading import find_exercise, grade_in_notebook\n"
            f"grade_in_notebook(find_exercise('ex01_fold_metrics'), {str(GOOD)!r}, timeout_s=20)"),
        nbformat.v4.new_code_cell(NO_MPL_CELL),
    ]
    run_notebook(nb, workdir, budget_s=120)
    graded = nb.cells[2].outputs
    assert len(graded) == 1 and graded[0]["name"] == "stdout", graded
    assert graded[0]["text"].startswith("ex01_fold_metrics: 10 / 10 points")
    exe, fast, cwd = nb.cells[0].outputs[0]["text"].split()
    assert Path(exe).resolve() == Path(sys.executable).resolve()
    assert fast == "1" and Path(cwd).resolve() == workdir.resolve()
    outputs = nb.cells[1].outputs
    assert len(outputs) == 1 and "image/png" in outputs[0]["data"]  # show() returns None: no repr

    bad = nbformat.v4.new_notebook()
    bad.cells = [nbformat.v4.new_code_cell("x = 1"), nbformat.v4.new_code_cell("raise ValueError('cell two broke')")]
    with pytest.raises(CellExecutionError, match="cell two broke"):
        run_notebook(bad, tmp_path, budget_s=120)


# ---- the rendered copies (docs/notebooks/, made by `python -m t2f_lite render-notebooks`)
RENDERED_DIR = NOTEBOOKS_DIR.parent / "docs" / "notebooks"
RENDERED_MAX_BYTES = 15_000_000


def _cells(nb: nbformat.NotebookNode) -> list[tuple[str, str]]:
    return [(c.cell_type, c.source) for c in nb.cells if c.cell_type in ("code", "markdown")]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_rendered_copy_is_current(path):
    """docs/notebooks/NAME.ipynb has the source's code and markdown cells, cell by cell, all executed."""
    copy = RENDERED_DIR / path.name
    render = f"python -m t2f_lite render-notebooks --only {path.stem}"
    assert copy.is_file(), f"{path.name} has no rendered copy in docs/notebooks/; run `{render}`"
    source, rendered = _cells(nbformat.read(path, as_version=4)), _cells(nbformat.read(copy, as_version=4))
    for i, (s, r) in enumerate(zip(source, rendered)):
        assert s == r, f"docs/notebooks/{path.name}, cell {i} ({s[0]}) differs from its source; run `{render}`"
    assert len(source) == len(rendered), (f"docs/notebooks/{path.name} has {len(rendered)} cells, its source "
                                          f"{len(source)}; run `{render}`")
    unrun = [i for i, c in enumerate(nbformat.read(copy, as_version=4).cells)
             if c.cell_type == "code" and c.source.strip() and c.execution_count is None]
    assert not unrun, f"docs/notebooks/{path.name}: code cells {unrun} were not executed; run `{render}`"


def test_rendered_copies_are_small_and_have_sources():
    copies = sorted(RENDERED_DIR.glob("*.ipynb"))
    orphans = sorted({p.name for p in copies} - {p.name for p in NOTEBOOKS})
    assert not orphans, f"docs/notebooks/ holds copies of no notebook: {orphans}"
    total = sum(p.stat().st_size for p in copies)
    assert total <= RENDERED_MAX_BYTES, f"docs/notebooks/ holds {total / 1e6:.1f} MB, more than 15 MB"
    import tempfile
    machine = [str(NOTEBOOKS_DIR.parent), str(Path(sys.prefix)), tempfile.gettempdir() + os.sep]
    for p in copies:
        text = p.read_text()
        found = [m for m in machine if m in text]
        assert not found, f"docs/notebooks/{p.name} shows this machine's paths {found} in its outputs"


def test_render_runs_full_mode_and_keeps_the_old_copy_on_failure(tmp_path):
    """render-notebooks' kernel runs without T2F_FAST and writes outputs; a failing notebook writes nothing."""
    from nbclient.exceptions import CellExecutionError

    from t2f_lite.commands import render_notebooks as rn

    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir()
    good = nbformat.v4.new_notebook()
    good.cells = [nbformat.v4.new_code_cell("import os\nprint('fast' if os.environ.get('T2F_FAST') == '1' else 'full')"),
                  nbformat.v4.new_code_cell("answer = None  # your code", metadata={"tags": ["student"]}),
                  nbformat.v4.new_code_cell("assert answer == 2, 'answer is still None: look at the cell above'",
                                            metadata={"tags": ["check", "raises-exception"]})]
    good.cells[1]["id"] = "student-answer"
    nbformat.write(good, src / "00_good.ipynb")
    bad = nbformat.v4.new_notebook()
    bad.cells = [nbformat.v4.new_code_cell("raise ValueError('broken')")]
    nbformat.write(bad, src / "01_bad.ipynb")
    (out / "01_bad.ipynb").parent.mkdir()
    (out / "01_bad.ipynb").write_text("old copy")
    assert [p.name for p in rn.notebook_paths(["01"], src)] == ["01_bad.ipynb"]
    with pytest.raises(ValueError, match="is no notebook"):
        rn.notebook_paths(["02"], src)
    with rn.full_mode_kernel() as kernel:
        rendered = nbformat.read(rn.render(src / "00_good.ipynb", out, kernel, timeout_s=120), as_version=4)
        with pytest.raises(CellExecutionError, match="broken"):
            rn.render(src / "01_bad.ipynb", out, kernel, timeout_s=120)
    assert rendered.cells[0].outputs[0]["text"] == "full\n"
    assert rendered.cells[1].source == "answer = None  # your code"            # left for the student
    assert _error(rendered.cells[2]) == ("AssertionError", "answer is still None: look at the cell above")
    text = (out / "00_good.ipynb").read_text()
    assert text == rn.jupyterlab_text(nbformat.reads(text, as_version=4), "00_good")   # opens clean
    assert (out / "01_bad.ipynb").read_text() == "old copy"
    assert sorted(p.name for p in out.iterdir()) == ["00_good.ipynb", "01_bad.ipynb"]   # no temp file left


# ---- the question format (markdown questions, folded answers, student-code checks)
QUESTION = re.compile(r"\*\*Question (\d+)\.\*\*")
PREDICT = "*Predict first:*"
FOLDED = re.compile(r"<details>\s*<summary>\s*Answer\s*</summary>(.*?)</details>", re.S)
PLAIN_ANSWER = re.compile(r"\*\*Answer\.?\*\*")
STUDENT_ID = re.compile(r"^student-[a-z0-9][a-z0-9-]*$")


def _param(path: Path):
    if path.stem in NOT_YET_CONVERTED:
        return pytest.param(path, id=path.name, marks=pytest.mark.xfail(
            strict=False, reason=f"{path.stem} is not yet in the question format (NOT_YET_CONVERTED)"))
    return pytest.param(path, id=path.name)


FORMAT_PARAMS = [_param(p) for p in NOTEBOOKS]


def student_checks(nb: nbformat.NotebookNode) -> list[tuple[int, int]]:
    """(student cell, check cell) index pairs: each student cell and the next code cell, which must be
    tagged "check" and "raises-exception"."""
    pairs = []
    for i, cell in enumerate(nb.cells):
        if "student" not in _tags(cell):
            continue
        j = next((k for k in range(i + 1, len(nb.cells)) if nb.cells[k].cell_type == "code"), None)
        if j is not None and {"check", "raises-exception"} <= set(_tags(nb.cells[j])):
            pairs.append((i, j))
    return pairs


def _names(source: str, ctx: type) -> set[str]:
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return set()
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ctx)}
    if ctx is ast.Store:
        names |= {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    return names


def question_report(nb: nbformat.NotebookNode, stem: str) -> tuple[dict[str, int], list[str]]:
    """Counts {"questions", "predict", "folded", "student_checks"} and the format's violations."""
    problems, numbers, predict = [], [], 0
    cells = nb.cells
    for k, cell in enumerate(cells):
        if cell.cell_type != "markdown":
            continue
        for m in PLAIN_ANSWER.finditer(FOLDED.sub("", cell.source)):
            problems.append(f"cell {k}: an answer in plain view ({m.group(0)!r} outside <details>)")
        found = list(QUESTION.finditer(cell.source))
        if len(found) > 1:
            problems.append(f"cell {k}: {len(found)} questions in one cell; give each its own")
        if not found:
            continue
        n = int(found[0].group(1))
        numbers.append(n)
        after = cell.source[found[0].end():]
        before_answer = FOLDED.split(after)[0]
        if PREDICT in before_answer:
            predict += 1
        else:
            problems.append(f"cell {k}, Question {n}: no {PREDICT!r} line before its answer")
        nxt = cells[k + 1] if k + 1 < len(cells) else None
        if not (FOLDED.search(after) or (nxt is not None and nxt.cell_type == "markdown"
                                          and not QUESTION.search(nxt.source) and FOLDED.search(nxt.source))):
            problems.append(f"cell {k}, Question {n}: no folded answer (<details><summary>Answer</summary>) "
                            "in this or the next markdown cell")
    if numbers != list(range(1, len(numbers) + 1)):
        problems.append(f"questions are numbered {numbers}, not 1..{len(numbers)}")
    folded = sum(len(FOLDED.findall(c.source)) for c in cells if c.cell_type == "markdown")
    solutions = load_solutions(stem)
    pairs = student_checks(nb)
    paired = {i for i, _ in pairs}
    for i, cell in enumerate(cells):
        if "student" not in _tags(cell):
            continue
        cid = cell.get("id", "")
        if not STUDENT_ID.match(cid):
            problems.append(f"cell {i}: a student cell's id must be 'student-<short-name>', got {cid!r}")
        if i not in paired:
            problems.append(f"cell {i} ({cid}): the next code cell must be tagged ['check', 'raises-exception']")
        if cid not in solutions:
            problems.append(f"cell {i} ({cid}): no solution in tests/solutions/notebooks/{stem}.json")
    for i, j in pairs:   # nothing after the check may read what the student cell defines
        defined = _names(cells[i].source, ast.Store)
        stored = set()
        for k in range(j + 1, len(cells)):
            if cells[k].cell_type != "code":
                continue
            used = (_names(cells[k].source, ast.Load) & defined) - stored - _names(cells[k].source, ast.Store)
            if used:
                problems.append(f"cell {k} reads {sorted(used)}, which the student cell {cells[i].get('id')!r} defines")
            stored |= _names(cells[k].source, ast.Store)
    if not numbers:
        problems.append("no questions")
    if not pairs:
        problems.append("no question answered in code (a student cell followed by its check cell)")
    counts = {"questions": len(numbers), "predict": predict, "folded": folded, "student_checks": len(pairs)}
    return counts, problems


@pytest.mark.parametrize("path", FORMAT_PARAMS)
def test_questions_predict_first_answers_folded_and_one_in_code(path):
    """Each question asks for a prediction, then folds its answer; >= 1 question is answered in code."""
    counts, problems = question_report(nbformat.read(path, as_version=4), path.stem)
    print(f"{path.stem}: {counts}")
    assert not problems, f"notebooks/{path.name} ({counts}):\n  " + "\n  ".join(problems)
    assert counts["folded"] >= counts["questions"] >= 1 and counts["student_checks"] >= 1


def _error(cell) -> tuple[str, str] | None:
    for out in cell.get("outputs", []):
        if out.get("output_type") == "error":
            return out.get("ename", ""), out.get("evalue", "")
    return None


def _stub_failure(student, check, ename_evalue) -> str | None:
    """None if the check failed as it should on the stub (an AssertionError with a message), else why not."""
    if ename_evalue is None:
        return f"the check cell after {student.get('id')!r} passed on the untouched stub"
    ename, evalue = ename_evalue
    if ename != "AssertionError":
        return f"the check cell after {student.get('id')!r} raised {ename}: {evalue[:200]}, not an AssertionError"
    if len(evalue.split()) < 3:
        return (f"the check cell after {student.get('id')!r} fails with the message {evalue!r}; "
                "the message must say what to look at")
    return None


@pytest.mark.parametrize("path", FORMAT_PARAMS)
def test_check_cells_fail_on_the_untouched_stub(path, kernel_env):
    """Each check cell fails, with its message, on the stub as the notebook ships it.

    Cheap first: the stub and its check alone in one kernel; a check that needs the notebook's
    earlier cells (it raised something else than an AssertionError) is run again after them, in fast mode."""
    nb = nbformat.read(path, as_version=4)
    pairs = student_checks(nb)
    assert pairs, f"notebooks/{path.name} has no student cell followed by its check cell"
    alone = nbformat.v4.new_notebook(metadata=nb.metadata)
    alone.cells = [nbformat.from_dict(json.loads(json.dumps(nb.cells[k]))) for i, j in pairs for k in (i, j)]
    client = NotebookClient(alone, kernel_name=KERNEL, timeout=120, allow_errors=True,
                            resources={"metadata": {"path": str(NOTEBOOKS_DIR)}})
    client.execute()
    results, in_context = {}, []
    for n, (i, j) in enumerate(pairs):
        stub_err, check_err = _error(alone.cells[2 * n]), _error(alone.cells[2 * n + 1])
        if stub_err is None and check_err is not None and check_err[0] == "AssertionError":
            results[j] = check_err
        else:
            in_context.append((i, j))
    if in_context:   # the untouched notebook up to the last such check cell
        last = max(j for _, j in in_context)
        prefix = nbformat.v4.new_notebook(metadata=nb.metadata)
        prefix.cells = [nbformat.from_dict(json.loads(json.dumps(c))) for c in nb.cells[:last + 1]]
        try:
            run_notebook(prefix, NOTEBOOKS_DIR)
        except (CellExecutionError, CellTimeoutError, DeadKernelError) as exc:
            pytest.fail(_failure(f"{path.name} up to cell {last}, stubs untouched", exc), pytrace=False)
        results.update({j: _error(prefix.cells[j]) for _, j in in_context})
    problems = [p for i, j in pairs if (p := _stub_failure(nb.cells[i], nb.cells[j], results[j]))]
    assert not problems, f"notebooks/{path.name}:\n  " + "\n  ".join(problems)


@pytest.mark.parametrize("path", FORMAT_PARAMS)
def test_rendered_outputs_print_no_table_wider_than_8_columns(path):
    copy = RENDERED_DIR / path.name
    assert copy.is_file(), f"{path.name} has no rendered copy in docs/notebooks/"
    wide = []
    for k, cell in enumerate(nbformat.read(copy, as_version=4).cells):
        for out in cell.get("outputs", []):
            text = out.get("text", "") + "".join(out.get("data", {}).get(m, "") for m in ("text/plain", "text/markdown"))
            wide += [(k, line.count("|") - 1) for line in text.splitlines()
                     if line.strip().startswith("|") and line.count("|") - 1 > 8]
    assert not wide, f"docs/notebooks/{path.name} prints markdown tables wider than 8 columns (cell, columns): {wide[:5]}"


# ---- notebooks that open clean: the committed file is what JupyterLab 4.7 saves
@pytest.mark.parametrize("path", NOTEBOOKS + sorted(RENDERED_DIR.glob("*.ipynb")),
                         ids=[f"notebooks/{p.name}" for p in NOTEBOOKS] + [f"docs/notebooks/{p.name}" for p in sorted(RENDERED_DIR.glob("*.ipynb"))])
def test_notebook_is_in_jupyterlab_saved_form(path):
    """Opening the notebook in JupyterLab 4.7 (ipykernel's python3 kernel) and autosaving it changes no byte."""
    from t2f_lite.commands import render_notebooks as rn

    text = path.read_text(encoding="utf-8")
    expected = rn.jupyterlab_text(nbformat.reads(text, as_version=4), path.stem)
    if text != expected:
        meta = json.loads(text).get("metadata", {})
        pytest.fail(f"{path.relative_to(NOTEBOOKS_DIR.parent)} is not in the form JupyterLab 4.7 saves (its kernelspec "
                    f"{meta.get('kernelspec')}, language_info {'set' if 'language_info' in meta else 'missing'}); "
                    "opening it would dirty the checkout. Run `python -m t2f_lite render-notebooks --normalise`",
                    pytrace=False)


def test_normalise_is_idempotent_and_keeps_cells():
    from t2f_lite.commands import render_notebooks as rn

    nb = nbformat.v4.new_notebook(metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                           "language": "python"}, "widgets": {"x": 1}})
    nb.cells = [nbformat.v4.new_markdown_cell("# a"), nbformat.v4.new_code_cell("x = 1")]
    del nb.cells[1]["id"]
    text = rn.jupyterlab_text(nb, "demo")
    again = rn.jupyterlab_text(nbformat.reads(text, as_version=4), "demo")
    assert text == again and text.endswith("}\n")
    back = nbformat.reads(text, as_version=4)
    assert [c.source for c in back.cells] == ["# a", "x = 1"] and all(c.get("id") for c in back.cells)
    assert back.metadata.kernelspec.display_name == "Python 3 (ipykernel)" and "widgets" not in back.metadata
    assert back.metadata.language_info.name == "python" and back.nbformat_minor == 5

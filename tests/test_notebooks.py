"""Every notebooks/*.ipynb runs top to bottom in fast mode (T2F_FAST=1), in a kernel of this interpreter.

One test per notebook; a failure shows the failing cell and its traceback. No notebook may import
matplotlib (checked in the source and, after the run, in the kernel's sys.modules).
"""
from __future__ import annotations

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


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs_in_fast_mode(path, kernel_env):
    nb = nbformat.read(path, as_version=4)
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
    good.cells = [nbformat.v4.new_code_cell("import os\nprint('fast' if os.environ.get('T2F_FAST') == '1' else 'full')")]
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
    assert (out / "01_bad.ipynb").read_text() == "old copy"
    assert sorted(p.name for p in out.iterdir()) == ["00_good.ipynb", "01_bad.ipynb"]   # no temp file left

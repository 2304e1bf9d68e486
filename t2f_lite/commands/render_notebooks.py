"""`python -m t2f_lite render-notebooks [--only NAME ...]`: the rendered copies in docs/notebooks/.

Each notebooks/NAME.ipynb is executed top to bottom in full mode (T2F_FAST unset) with nbclient, in a
kernel of this interpreter started in notebooks/, and written with its outputs (pictures included)
to docs/notebooks/NAME.ipynb, atomically (a failing notebook leaves the old copy as it was). The
copies are for reading on the web; tests/test_notebooks.py fails when a copy's cells differ from its
source's. Prints one line per notebook: its name, the seconds it took and the copy's size.

`--normalise` executes nothing: it rewrites every source notebook and rendered copy (or those of
`--only`) in the exact form JupyterLab 4.7 with ipykernel saves (`jupyterlab_text`), so that opening
a notebook and letting it autosave leaves the checkout clean; it prints the files it changed.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

from t2f_lite.commands.common import first_paragraph
from t2f_lite.io import write_text

if TYPE_CHECKING:
    import nbformat

ROOT = Path(__file__).resolve().parents[2]
SOURCE_DIR = ROOT / "notebooks"
RENDER_DIR = ROOT / "docs" / "notebooks"
KERNEL = "t2f-render-python3"
DEFAULT_TIMEOUT_S = 1800.0


# What JupyterLab 4.7 writes when it saves a notebook run by ipykernel's "python3" kernel: the
# kernelspec's display name of ipykernel's spec, the kernel's language_info (kernel_info reply,
# this interpreter's version), nbformat 4.5 with cell ids, JSON indented by 1 with sorted keys
# and a trailing newline (jupyter_server's nbformat.write).
JUPYTERLAB_KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}


def jupyterlab_language_info() -> dict:
    """The language_info ipykernel reports (and JupyterLab stores): name, version, mimetype, ..."""
    from ipykernel.ipkernel import IPythonKernel

    return json.loads(json.dumps(IPythonKernel.language_info))


def _cell_id(stem: str, index: int, source: str) -> str:
    import hashlib

    return hashlib.sha1(f"{stem}:{index}:{source}".encode()).hexdigest()[:8]


def normalise(nb: "nbformat.NotebookNode", stem: str = "notebook") -> "nbformat.NotebookNode":
    """The notebook in JupyterLab 4.7's saved form, in place: nbformat 4.5, every cell with an id
    (a missing or repeated one gets a stable hash of its stem, position and source), the kernelspec
    and language_info JupyterLab writes; the widgets state and nothing else of the metadata dropped."""
    import nbformat

    if nb.get("nbformat") != 4:
        raise ValueError(f"{stem}: nbformat {nb.get('nbformat')} notebooks are not supported, only 4")
    nb.nbformat_minor = 5
    seen = set()
    for i, cell in enumerate(nb.cells):
        cid = cell.get("id")
        if not isinstance(cid, str) or not cid or cid in seen:
            cell["id"] = _cell_id(stem, i, cell.get("source", ""))
        seen.add(cell["id"])
    nb.metadata.pop("widgets", None)
    nb.metadata["kernelspec"] = nbformat.from_dict(dict(JUPYTERLAB_KERNELSPEC))
    nb.metadata["language_info"] = nbformat.from_dict(jupyterlab_language_info())
    return nb


def jupyterlab_text(nb: "nbformat.NotebookNode", stem: str = "notebook") -> str:
    """The file text JupyterLab 4.7 saves for this notebook (normalised, JSON indent 1, sorted keys,
    trailing newline): a committed notebook equal to it stays clean when opened and autosaved."""
    import nbformat

    return nbformat.writes(normalise(nb, stem)) + "\n"


def normalise_files(paths: list[Path]) -> list[Path]:
    """Rewrite each notebook file in JupyterLab's saved form (atomically); returns those that changed."""
    import nbformat

    changed = []
    for path in paths:
        path = Path(path)
        old = path.read_text(encoding="utf-8")
        new = jupyterlab_text(nbformat.reads(old, as_version=4), path.stem)
        if new != old:
            write_text(path, new)
            changed.append(path)
    return changed


def notebook_paths(only: list[str] | None = None, source_dir: Path = SOURCE_DIR) -> list[Path]:
    """The source notebooks to render: all of source_dir/*.ipynb, or those `only` names.

    A name may be given with or without ".ipynb" or as its number prefix ("05"); an unknown or
    ambiguous name is a ValueError that lists the notebooks there are.
    """
    paths = sorted(Path(source_dir).glob("*.ipynb"))
    if not paths:
        raise FileNotFoundError(f"no notebooks in {source_dir}")
    if not only:
        return paths
    chosen = []
    for name in only:
        stem = Path(name).name.removesuffix(".ipynb")
        hits = [p for p in paths if p.stem == stem] or [p for p in paths if p.stem.split("_")[0] == stem]
        if len(hits) != 1:
            known = ", ".join(p.stem for p in paths)
            what = "matches several notebooks" if hits else "is no notebook"
            raise ValueError(f"{name!r} {what}; the notebooks are: {known}")
        if hits[0] not in chosen:
            chosen.append(hits[0])
    return chosen


@contextmanager
def full_mode_kernel() -> Iterator[str]:
    """A kernelspec that runs this interpreter (sys.executable) without T2F_FAST, found via JUPYTER_PATH."""
    saved = {k: os.environ.get(k) for k in ("JUPYTER_PATH", "T2F_FAST")}
    with tempfile.TemporaryDirectory(prefix="t2f-render-") as root:
        spec_dir = Path(root) / "kernels" / KERNEL
        spec_dir.mkdir(parents=True)
        spec = {"argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}",
                         "--IPKernelApp.log_level=ERROR"],
                "display_name": "t2f_lite render kernel", "language": "python",
                "env": {"PYTHONHASHSEED": "0"}}
        (spec_dir / "kernel.json").write_text(json.dumps(spec))
        os.environ["JUPYTER_PATH"] = os.pathsep.join([root] + ([saved["JUPYTER_PATH"]] if saved["JUPYTER_PATH"] else []))
        os.environ.pop("T2F_FAST", None)   # the kernel inherits this environment: full mode
        try:
            yield KERNEL
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


def render(source: Path, out_dir: Path, kernel: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> Path:
    """Execute one notebook in full mode and write it with its outputs to out_dir/<name>, atomically.

    The kernel starts in the source's folder (as `jupyter lab notebooks/` would). A failing cell
    raises nbclient's CellExecutionError and writes nothing.
    """
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(source, as_version=4)
    client = NotebookClient(nb, kernel_name=kernel, timeout=int(timeout_s), allow_errors=False,
                            record_timing=False, resources={"metadata": {"path": str(source.parent)}})
    client.execute()
    return write_text(Path(out_dir) / source.name, jupyterlab_text(nb, source.stem))


def main(argv: list[str]) -> int:
    """`python -m t2f_lite render-notebooks [--only NAME ...] [--out DIR] [--timeout S]`."""
    parser = argparse.ArgumentParser(prog="python -m t2f_lite render-notebooks",
                                     description=first_paragraph(__doc__))
    parser.add_argument("--only", nargs="+", metavar="NAME", default=None,
                        help="render only these notebooks (e.g. 01_cloth_simulation or 01); default: all")
    parser.add_argument("--out", default=str(RENDER_DIR), help="folder of the copies (default docs/notebooks)")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S,
                        help=f"seconds allowed per cell (default {DEFAULT_TIMEOUT_S:g})")
    parser.add_argument("--normalise", action="store_true",
                        help="execute nothing: rewrite the sources and their copies in JupyterLab 4.7's saved form")
    args = parser.parse_args(argv)
    if args.normalise:
        paths = notebook_paths(args.only)
        copies = [Path(args.out) / p.name for p in paths if (Path(args.out) / p.name).is_file()]
        for path in normalise_files(paths + copies):
            print(f"normalised {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
        return 0
    if not args.timeout > 0:
        raise ValueError(f"--timeout must be a positive number of seconds, got {args.timeout}")
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    paths = notebook_paths(args.only)
    failed = []
    with full_mode_kernel() as kernel:
        for path in paths:
            start = time.monotonic()
            try:
                out = render(path, Path(args.out), kernel, args.timeout)
            except (CellExecutionError, CellTimeoutError, DeadKernelError) as exc:
                failed.append(path.stem)
                print(f"{path.stem}: FAILED after {time.monotonic() - start:.0f} s, copy left as it was:\n"
                      f"{str(exc)[-2000:]}", file=sys.stderr, flush=True)
                continue
            print(f"{path.stem}: {time.monotonic() - start:.0f} s, {out.stat().st_size / 1e6:.2f} MB", flush=True)
    if failed:
        print(f"error: {len(failed)} notebook(s) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0

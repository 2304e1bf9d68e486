"""`python -m t2f_lite render-notebooks [--only NAME ...]`: the rendered copies in docs/notebooks/.

Each notebooks/NAME.ipynb is executed top to bottom in full mode (T2F_FAST unset) with nbclient, in a
kernel of this interpreter started in notebooks/, and written with its outputs (pictures included)
to docs/notebooks/NAME.ipynb, atomically (a failing notebook leaves the old copy as it was). The
copies are for reading on the web; tests/test_notebooks.py fails when a copy's cells differ from its
source's. Prints one line per notebook: its name, the seconds it took and the copy's size.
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
from typing import Iterator

from t2f_lite.commands.common import first_paragraph
from t2f_lite.io import write_text

ROOT = Path(__file__).resolve().parents[2]
SOURCE_DIR = ROOT / "notebooks"
RENDER_DIR = ROOT / "docs" / "notebooks"
KERNEL = "t2f-render-python3"
DEFAULT_TIMEOUT_S = 1800.0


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
    nb.metadata.pop("widgets", None)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    return write_text(Path(out_dir) / source.name, nbformat.writes(nb))


def main(argv: list[str]) -> int:
    """`python -m t2f_lite render-notebooks [--only NAME ...] [--out DIR] [--timeout S]`."""
    parser = argparse.ArgumentParser(prog="python -m t2f_lite render-notebooks",
                                     description=first_paragraph(__doc__))
    parser.add_argument("--only", nargs="+", metavar="NAME", default=None,
                        help="render only these notebooks (e.g. 01_cloth_simulation or 01); default: all")
    parser.add_argument("--out", default=str(RENDER_DIR), help="folder of the copies (default docs/notebooks)")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S,
                        help=f"seconds allowed per cell (default {DEFAULT_TIMEOUT_S:g})")
    args = parser.parse_args(argv)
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

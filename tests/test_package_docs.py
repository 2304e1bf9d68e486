"""Every sub-package's `__init__.py` docstring is its room label: the paper section (or what it serves),
one line per file it holds, and its entry points, each a name some module of the package defines."""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import t2f_lite

ROOT = Path(t2f_lite.__file__).resolve().parent
PACKAGES = sorted(p.parent.name for p in ROOT.glob("*/__init__.py"))


def _label(pkg: str) -> str:
    return ast.get_docstring(ast.parse((ROOT / pkg / "__init__.py").read_text())) or ""


def _defined(pkg: str) -> set[str]:
    names = set()
    for path in (ROOT / pkg).glob("*.py"):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, ast.Assign):
                names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return names


def test_the_walk_sees_the_sub_packages():
    assert {"sim", "data", "perception", "training", "planning", "robot", "system", "viz"} <= set(PACKAGES)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_label_names_every_file_once(pkg):
    text = _label(pkg)
    files = sorted(p.name for p in (ROOT / pkg).iterdir()
                   if p.is_file() and p.name != "__init__.py" and p.suffix in (".py", ".jsonl"))
    assert files, pkg
    listed = re.findall(r"^\s{4}(\S+\.(?:py|jsonl))\s{2,}\S", text, flags=re.M)
    assert sorted(listed) == files, f"{pkg}/__init__.py lists {sorted(listed)}, the folder holds {files}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_label_gives_section_and_entry_points_that_exist(pkg):
    text = _label(pkg)
    first = text.splitlines()[0]
    assert len(first) > 40 and first != pkg, f"{pkg}: the first line says what the room holds"
    if pkg not in ("bench", "commands"):
        assert re.search(r"section|algorithm|figure", text.split("Files:")[0]), \
            f"{pkg}: the label names its paper section"
    assert "Entry points:" in text, pkg
    entry = text.split("Entry points:")[1]
    called = re.findall(r"([A-Za-z_][A-Za-z0-9_]*)\(", entry)
    called += [n for n in re.findall(r"\b([a-z_0-9]+\.[a-z_]+)\b", entry) if not n.endswith((".py", ".jsonl"))]
    assert called, f"{pkg}: no entry point named"
    defined = _defined(pkg)
    for name in called:
        head, _, tail = name.partition(".")
        if tail:                                   # module.function: the module's own definition
            mod = ROOT / pkg / f"{head}.py"
            if not mod.exists():
                continue                           # e.g. a shell command's words
            names = {n.name for n in ast.parse(mod.read_text()).body
                     if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
            assert tail in names, f"{pkg}/__init__.py names {name}, which {head}.py does not define"
        else:
            assert head in defined, f"{pkg}/__init__.py names {head}, which no module of {pkg}/ defines"

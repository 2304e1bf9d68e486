"""Every sub-package's `__init__.py` docstring is its room label: the paper section (or what it serves),
one line per file it holds, and its entry points, each a name some module of the package defines,
called with parameters its signature has; and the command list names every benchmark."""
from __future__ import annotations

import ast
import importlib
import inspect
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
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                names.update(t.id for t in targets if isinstance(t, ast.Name))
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


def _definitions(pkg: str, name: str) -> list[tuple[str, str]]:
    """(module, name) of every top-level function or class `name` in pkg/, for "module.name" only
    in that module; [] when nothing defines it."""
    head, _, tail = name.rpartition(".")
    paths = [ROOT / pkg / f"{head}.py"] if head else sorted((ROOT / pkg).glob("*.py"))
    return [(path.stem, tail) for path in paths if path.exists()
            for node in ast.parse(path.read_text()).body
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name == tail]


def _check_call(pkg: str, name: str, args: str) -> None:
    """The label's `name(args)` against the signature of each definition of `name` in pkg/: the
    listed parameters exist, in the signature's order, with the defaults the label gives, and
    every parameter without a default is listed."""
    defs = _definitions(pkg, name)
    assert defs, f"{pkg}/__init__.py names {name}(...), which no module of {pkg}/ defines"
    listed = [a.strip() for a in args.replace("\n", " ").split(",") if a.strip()]
    for module, attr in defs:
        obj = getattr(importlib.import_module(f"t2f_lite.{pkg}.{module}"), attr)
        params = {k: v for k, v in inspect.signature(obj).parameters.items()
                  if v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)}
        where = f"{pkg}/__init__.py gives {name}({', '.join(listed)}), {module}.{attr}{inspect.signature(obj)}"
        names = [a.partition("=")[0].strip() for a in listed]
        assert all(n in params for n in names), f"{where}: {[n for n in names if n not in params]} unknown"
        order = [list(params).index(n) for n in names]
        assert order == sorted(order), f"{where}: not in the signature's order"
        required = [k for k, v in params.items() if v.default is v.empty]
        assert all(k in names for k in required), f"{where}: {[k for k in required if k not in names]} missing"
        for a in listed:
            n, eq, default = a.partition("=")
            if eq:
                assert repr(params[n.strip()].default) == default.strip(), f"{where}: default of {n}"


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
    calls = re.findall(r"\b([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)?)\(([^()]*)\)", entry)
    assert calls, f"{pkg}: no entry point named with its parameters"
    for name, args in calls:
        _check_call(pkg, name, args)
    bare = re.sub(r"`[^`]*`", "", re.sub(r"\([^()]*\)", "", entry))    # shell commands are not names
    for name in re.findall(r"\b([a-z_0-9]+\.[a-z_]+)\b", bare):
        if not name.endswith((".py", ".jsonl")) and (ROOT / pkg / f"{name.partition('.')[0]}.py").exists():
            assert _definitions(pkg, name), f"{pkg}/__init__.py names {name}, which is not defined there"
    for name in (s.strip() for s in bare.split(",")):                   # a name alone: TASKS, rule_based
        if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            assert name in _defined(pkg), f"{pkg}/__init__.py names {name}, which no module of {pkg}/ defines"


def test_entry_point_check_sees_a_wrong_signature():
    """The signature check itself: a listed parameter the function lacks, a missing required one,
    the wrong order and a wrong default are each refused."""
    for bad in ("demos, minutes, episodes, seed, workdir, cells", "demos, episodes, seed, workdir",
                "demos, seed, episodes, workdir, cells", "demos, episodes, seed, workdir, cells, threads=3"):
        with pytest.raises(AssertionError):
            _check_call("experiments", "ablate.ablate", bad)
    _check_call("experiments", "ablate.ablate", "demos, episodes, seed, workdir, cells, threads=2")


def test_command_list_names_every_benchmark():
    from t2f_lite.commands.bench import BENCHES
    from t2f_lite.commands.main import COMMANDS

    listed = re.findall(r"\w+", COMMANDS["bench"][1].partition("bench ")[2].partition("(")[0])
    assert listed == list(BENCHES), f"`python -m t2f_lite --help` lists benchmarks {listed}, bench.py has {BENCHES}"

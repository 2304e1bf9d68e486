"""Recipes (training/recipes.py, `python -m t2f_lite recipe`): the command lines that make a checkpoint
from nothing, and the command-line surface they use (train, pretrain, dataset, --threads)."""
from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest
import torch

from t2f_lite.commands import train as train_command
from t2f_lite.commands.main import COMMANDS, main
from t2f_lite.perception import model as M
from t2f_lite.training import recipes
from t2f_lite.cpu import default_threads
from t2f_lite.training.options import peak_rss_mb


@pytest.fixture(autouse=True)
def _threads(monkeypatch):
    """`main(["--threads", N, ...])` sets T2F_THREADS: restored after every test."""
    monkeypatch.setenv("T2F_THREADS", "2")


@pytest.mark.parametrize("name", list(recipes.RECIPES))
def test_recipe_commands_are_t2f_lite_command_lines(name):
    """recipe_commands: every line a `python -m t2f_lite [--threads N] <command>` line with "{out}"
    replaced (default runs/<name>); every train line parses with train's own parser."""
    lines = recipes.recipe_commands(name)
    assert lines == [c.replace("{out}", f"runs/{name}") for c in recipes.RECIPES[name]]
    assert recipes.recipe_commands(name, "elsewhere/x") == [c.replace("{out}", "elsewhere/x")
                                                              for c in recipes.RECIPES[name]]
    assert not any("{out}" in c for c in lines)
    for text in lines:
        argv = shlex.split(text)
        assert argv[:3] == ["python", "-m", "t2f_lite"], text
        command = recipes.command_name(argv)
        assert command in COMMANDS, text
        if command == "train":
            rest = argv[argv.index("train") + 1:]
            a = train_command.parser().parse_args(rest)          # argparse exits on an unknown option
            assert a.out.startswith(f"runs/{name}/"), text
    names = [recipes.command_name(shlex.split(c)) for c in lines]
    assert names[-1] == "evaluate" and "train" in names and names[0] == "dataset"


def test_quick_recipe_is_dataset_train_evaluate():
    """quick: 3,000 fresh demonstrations, `train` with its defaults (the shipped frozen encoder,
    train.TRAIN_DEFAULTS), an evaluation written to JSON."""
    from t2f_lite.training.train import QUICK_DEMOS, TRAIN_DEFAULTS

    lines = recipes.recipe_commands("quick", "q")
    assert [recipes.command_name(shlex.split(c)) for c in lines] == ["dataset", "train", "evaluate"]
    assert f"--n {QUICK_DEMOS}" in lines[0] and "--out q/train3k" in lines[0]
    train = train_command.parser().parse_args(shlex.split(lines[1])[4:])
    assert train.data == ["q/train3k"] and train.init is None and train.steps == TRAIN_DEFAULTS["steps"]
    assert "--checkpoint q/quick.pt" in lines[2] and "--out q/quick_eval.json" in lines[2]
    assert recipes.command_name(shlex.split("python -m t2f_lite --threads 1 train --steps 2")) == "train"
    with pytest.raises(ValueError, match="unknown recipe 'slow'; allowed: quick, benchmark, full"):
        recipes.recipe_commands("slow")


@pytest.mark.parametrize("name", ["benchmark", "full"])
def test_recipe_is_the_model_cards_recipe(name):
    """The benchmark and full recipes are the command lists of their model cards (when the card has
    a "recipe" list)."""
    card = json.loads(M.CHECKPOINTS[name].with_suffix(".json").read_text())
    if "recipe" not in card:
        pytest.skip(f"the {name} model card has no 'recipe' list")
    assert recipes.recipe_commands(name) == card["recipe"]


def test_recipe_cli_dry_run_and_errors(capsys):
    for name in recipes.RECIPES:
        assert main(["recipe", name, "--dry-run"]) == 0
        assert capsys.readouterr().out.splitlines() == recipes.recipe_commands(name)
    assert main(["recipe", "quick", "--dry-run", "--out", "there"]) == 0
    assert capsys.readouterr().out.splitlines() == recipes.recipe_commands("quick", "there")
    assert main(["recipe", "bogus", "--dry-run"]) == 2
    assert "invalid choice: 'bogus'" in capsys.readouterr().err
    assert recipes.run_recipe("quick", "nowhere", dry_run=True) == {
        "recipe": "quick", "commands": recipes.recipe_commands("quick", "nowhere"), "seconds": [], "total_s": 0.0}
    assert not Path("nowhere").exists()


def test_run_recipe_runs_times_and_records_each_command(tmp_path, monkeypatch, capfd):
    """run_recipe: each line in a subprocess, in order, timed, recipe.json written after each; a
    `dataset` line whose folder has its index is skipped; a failing line stops the recipe with a
    RuntimeError naming it, recipe.json showing how far it went."""
    monkeypatch.setitem(recipes.RECIPES, "tiny", [
        "python -m t2f_lite plan --list",
        "python -m t2f_lite dataset --out {out}/made --n 1",
        "python -m t2f_lite --threads 1 plan --list"])
    out = tmp_path / "r"
    (out / "made").mkdir(parents=True)
    (out / "made" / "index.json").write_text("{}")              # a complete folder: not made again
    record = recipes.run_recipe("tiny", out)
    assert record["recipe"] == "tiny" and record["commands"] == recipes.recipe_commands("tiny", out)
    assert len(record["seconds"]) == 3 and all(s >= 0 for s in record["seconds"])
    assert record["total_s"] >= sum(record["seconds"]) - 0.3
    assert json.loads((out / "recipe.json").read_text()) == record
    printed = capfd.readouterr().out                           # the subprocesses' output too
    assert f"$ python -m t2f_lite dataset --out {out}/made --n 1   (exists: skipped)" in printed
    assert printed.count("Fold the towel in half twice") == 2 and not (out / "made" / "shard_00000.npz").exists()
    monkeypatch.setitem(recipes.RECIPES, "broken", ["python -m t2f_lite plan --list",
                                                    "python -m t2f_lite plan --bogus-option",
                                                    "python -m t2f_lite plan --list"])
    with pytest.raises(RuntimeError, match=r"recipe broken: `python -m t2f_lite plan --bogus-option` exited "
                                           r"with status 2"):
        recipes.run_recipe("broken", tmp_path / "b")
    done = json.loads((tmp_path / "b" / "recipe.json").read_text())
    assert len(done["seconds"]) == 1 and len(done["commands"]) == 3


@pytest.mark.parametrize("command", ["train", "pretrain", "dataset"])
def test_help_lists_at_most_twelve_options(command, capsys):
    """`python -m t2f_lite <command> --help`: at most 12 option lines (-h included)."""
    assert main([command, "--help"]) == 0
    lines = capsys.readouterr().out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("options:"))
    section = []
    for line in lines[start + 1:]:
        if not line.strip():
            break
        section.append(line)
    options = [line for line in section if line.startswith("  -")]
    assert options[0].startswith("  -h, --help") and 2 <= len(options) <= 12, options
    assert not any(word in line for line in options for word in ("--threads", "--minutes", "--outcomes",
                                                                  "--captions", "--gate", "--occluders"))


def test_removed_options_are_refused(capsys):
    for argv in (["dataset", "--out", "x", "--n", "1", "--outcomes"], ["train", "--minutes", "1"],
                 ["pretrain", "--captions", "steps"], ["train", "--threads", "1"]):
        assert main(argv) == 2, argv
        assert "unrecognized arguments" in capsys.readouterr().err, argv


def test_threads_go_before_the_command(monkeypatch, capsys):
    """`python -m t2f_lite --threads N <command>` sets T2F_THREADS (cpu.default_threads reads it);
    anything but an integer >= 1 is refused with the usage."""
    assert main(["--threads", "1", "plan", "--list"]) == 0
    assert "Fold the towel in half twice" in capsys.readouterr().out
    assert default_threads() == 1
    for argv in (["--threads", "x", "plan", "--list"], ["--threads", "0", "plan"], ["--threads"],
                 ["--threads", "-1", "plan"]):
        assert main(argv) == 2, argv
        assert "error: --threads takes an integer >= 1, before the command" in capsys.readouterr().err
    monkeypatch.setenv("T2F_THREADS", "3")
    assert default_threads() == 3
    monkeypatch.setenv("T2F_THREADS", "two")
    with pytest.raises(ValueError, match=r"T2F_THREADS \(python -m t2f_lite --threads N\) must be an integer >= 1, got 'two'"):
        default_threads()
    assert main(["--help"]) == 0 and "usage: python -m t2f_lite [--threads N] <command>" in capsys.readouterr().out


def test_peak_rss_is_this_process_in_megabytes():
    big = bytearray(64 * 1024 * 1024)            # 64 MB touched: the peak is at least that
    big[::4096] = b"x" * len(big[::4096])
    assert peak_rss_mb() >= 64
    del big


@pytest.mark.slow
def test_train_cli_end_to_end_on_a_tiny_folder(tmp_path, capsys):
    """`python -m t2f_lite --threads 1 train --data DIR --steps 2`: the shipped architecture from the
    shipped frozen encoder, 2 steps on 4 generated demonstrations; prints the peak memory; the
    checkpoint has the default configuration and the frozen encoder's base weights."""
    from t2f_lite.data.dataset import generate

    data = generate(tmp_path / "d", 4, seed=5, workers=1, progress=False)
    out = tmp_path / "p.pt"
    assert main(["--threads", "1", "train", "--data", str(data), "--steps", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"loaded 4 demonstrations from {data}" in printed and "trained 2 steps" in printed
    peak = [line for line in printed.splitlines() if line.startswith("peak resident memory: ")]
    assert len(peak) == 1 and peak[0].endswith(" MB") and int(peak[0].split()[3]) > 0
    m = M.load_model(out)
    assert {k: v for k, v in m.config.items() if k != "vocab"} == M.DEFAULT_CONFIG
    assert m.meta["steps"] == 2 and m.meta["kind"] == "benchmark" and m.meta["data"] == ["d"]
    _, frozen = M.frozen_backbone()
    base = M.frozen_backbone(out)[1]
    assert all(torch.equal(base[k], frozen[k]) for k in frozen)          # the encoder stayed frozen


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="this machine has CUDA")
@pytest.mark.parametrize("argv", [["demo", "Fold the towel", "--device", "cuda"],
                                  ["evaluate", "--episodes", "1", "--device", "cuda"],
                                  ["bench", "model", "--fast", "--device", "cuda"]])
def test_device_cuda_without_cuda_is_a_clear_error(argv, capsys, tmp_path, monkeypatch):
    """--device cuda on a machine without CUDA: exit 2 and a message naming what is available."""
    from t2f_lite.commands.main import main as cli

    monkeypatch.chdir(tmp_path)
    assert cli(argv) == 2
    assert "no CUDA device" in capsys.readouterr().err


def test_the_quick_recipes_train_line_is_train_with_no_option():
    """The quick recipe's train line is `train` with its defaults (TRAIN_DEFAULTS: no --set, --steps,
    --lr, --seed or --init), on the data it made; every other recipe's train line writes out each
    value that differs from the defaults (the learning rate included)."""
    from t2f_lite.training.recipes import recipe_commands
    from t2f_lite.training.train import TRAIN_DEFAULTS

    line = shlex.split(next(c for c in recipe_commands("quick", "Q") if " train " in c))
    assert not {"--set", "--steps", "--lr", "--seed", "--init"} & set(line) and line[line.index("--data") + 1] == "Q/train3k"
    for name in ("benchmark", "full"):
        for c in recipe_commands(name):
            if " train " in c:
                argv = shlex.split(c)
                a = train_command.parser().parse_args(argv[argv.index("train") + 1:])
                assert "--lr" in argv and "--steps" in argv and a.lr != TRAIN_DEFAULTS["lr"], c


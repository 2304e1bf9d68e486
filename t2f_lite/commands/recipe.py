"""`python -m t2f_lite recipe NAME [--out DIR] [--dry-run]`: make a perception checkpoint from
nothing, its data, pretraining and training stages, then the evaluation its card reports
(training/recipes.py). NAME: quick (a few minutes: the shipped frozen encoder, fresh adapters,
fusion and decoders), benchmark or full (the shipped checkpoints, as their model cards list them).
"""
from __future__ import annotations

import argparse

from t2f_lite.commands.common import first_paragraph
from t2f_lite.training.recipes import RECIPES, recipe_commands, run_recipe


def main(argv: list[str]) -> int:
    """`python -m t2f_lite recipe`: see the module docstring."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite recipe", description=first_paragraph(__doc__))
    ap.add_argument("name", choices=tuple(RECIPES), help="the recipe")
    ap.add_argument("--out", default=None, help="its folder (default runs/NAME)")
    ap.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    a = ap.parse_args(argv)
    if a.dry_run:
        print("\n".join(recipe_commands(a.name, a.out)))
        return 0
    record = run_recipe(a.name, a.out)
    steps = ", ".join(f"{s:.0f} s" for s in record["seconds"])
    print(f"recipe {a.name}: {record['total_s']:.0f} s in all ({steps})")
    return 0

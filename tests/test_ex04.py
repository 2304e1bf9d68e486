"""Exercise 4 (cross-attention fusion): the stub scores 0, a correct answer full marks, a wrong one loses points."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex04_cross_attention"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_ignoring_the_mask_loses_the_mask_points():
    result = grade(EX, SOLUTIONS / "ex04_cross_attention_wrong.py")
    rows = _by_name(result)
    assert not rows["attention with a key mask"]["passed"]
    assert not rows["eqs. 3-8 with masked tokens"]["passed"]
    assert rows["eqs. 3-8, all tokens valid"]["passed"]
    assert result["score"] == 6.0, result["score"]

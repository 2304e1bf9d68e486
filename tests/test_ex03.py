"""Exercise 3 (the DoRA layer): the stub scores 0, a correct answer full marks, wrong ones lose points."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex03_dora"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
GRADIENT_CHECK = "gradients with ||V|| detached (section 4.3)"


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_norm_not_detached_loses_only_the_gradient_points():
    result = grade(EX, SOLUTIONS / "ex03_dora_wrong.py")
    rows = _by_name(result)
    assert not rows[GRADIENT_CHECK]["passed"]
    assert "lora_A" in rows[GRADIENT_CHECK]["message"]
    assert result["score"] == result["max_score"] - rows[GRADIENT_CHECK]["points"]


def test_column_norm_loses_points(tmp_path):
    good = (SOLUTIONS / "ex03_dora_good.py").read_text()
    assert good.count("dim=1") == 2
    wrong = tmp_path / "column_norm.py"
    wrong.write_text(good.replace("dim=1", "dim=0"))       # the (in x out) paper reading, misapplied
    result = grade(EX, wrong)
    rows = _by_name(result)
    assert not rows["init_magnitude is one norm per output feature"]["passed"]
    assert not rows["dora_merge matches the reference"]["passed"]
    assert result["score"] <= 3.0, result["score"]

"""Exercise 2 (the instruction splitter and the Gaussian target): the stub scores 0, a correct answer
written from the README alone full marks, a subtly wrong one loses exactly the points of its bugs."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade, report

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex02_instruction_and_heatmap"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
GOOD = SOLUTIONS / "ex02_instruction_and_heatmap_good.py"
WRONG = SOLUTIONS / "ex02_instruction_and_heatmap_wrong.py"
EDGE = "split_instruction edge cases (hand, AND, spaces)"
NO_AND = "split_instruction without 'and' raises ValueError"
SCALED = "gaussian_heatmap sigma scales with the size"


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_stub_holds_no_solution():
    src = (EX / "student.py").read_text()
    assert src.count("raise NotImplementedError") == 2
    assert "t2f_lite" not in src.split('"""', 2)[-1]  # the stub does not import the reference


def test_substring_split_and_unscaled_sigma_lose_their_points():
    result = grade(EX, WRONG)
    rows = _by_name(result)
    assert not rows[EDGE]["passed"]
    assert "left-hand" in rows[EDGE]["message"]
    assert not rows[NO_AND]["passed"]
    assert "waistband" in rows[NO_AND]["message"]
    assert not rows[SCALED]["passed"]
    assert "size=64" in rows[SCALED]["message"]
    assert rows["gaussian_heatmap matches the reference at 224"]["passed"]  # right where sigma is 5
    lost = sum(rows[n]["points"] for n in (EDGE, NO_AND, SCALED))
    assert result["score"] == result["max_score"] - lost, report(result)


def test_swapped_axes_lose_the_heatmap_points(tmp_path):
    good = GOOD.read_text()
    needle = "return np.outer(rows, cols)"
    assert good.count(needle) == 1
    wrong = tmp_path / "swapped.py"
    wrong.write_text(good.replace(needle, "return np.outer(cols, rows)"))  # u taken as the row
    rows = _by_name(grade(EX, wrong))
    assert not rows["gaussian_heatmap matches the reference at 224"]["passed"]
    assert not rows["gaussian_heatmap edges, given sigma, bad centre"]["passed"]
    assert rows[EDGE]["passed"]

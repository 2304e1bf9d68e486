"""Exercise 5 (the plan parser and validator): the stub scores 0, a correct answer written from the
README alone full marks, the containment-matching validator loses the injection points."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex05_plan_parser"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
INJECTION = "validate: text injected around a sub-task"


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_containment_validator_loses_the_injection_points():
    result = grade(EX, SOLUTIONS / "ex05_plan_parser_wrong.py")
    rows = _by_name(result)
    assert not rows[INJECTION]["passed"]
    assert "should raise ValueError, but returned" in rows[INJECTION]["message"]
    assert rows["validate: every template and synonym"]["passed"]  # it is only the strictness
    # parse_plan's check lends the reference's validate: the validator's bug is not counted twice
    assert rows["parse_plan: canonical plans, errors on invalid"]["passed"]
    assert result["score"] == result["max_score"] - 2.0


def test_dropping_the_same_part_rule_loses_points(tmp_path):
    good = (SOLUTIONS / "ex05_plan_parser_good.py").read_text()
    needle = "            if pick == place:\n"
    assert good.count(needle) == 1
    wrong = tmp_path / "same_part.py"
    wrong.write_text(good.replace(needle, "            if False:\n"))
    rows = _by_name(grade(EX, wrong))
    assert not rows["validate: same part twice, wrong garment, no 'and'"]["passed"]
    assert rows[INJECTION]["passed"]

"""Every graded exercise: the stub scores 0 and holds no solution, the correct answer full marks,
the subtly wrong one loses points but not all. Each exercise's own test file checks which points
its wrong answer loses."""
from __future__ import annotations

from pathlib import Path

import pytest

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
EXERCISES = sorted(p.name for p in (ROOT / "exercises").iterdir() if (p / "checks.py").is_file())


def test_every_exercise_has_both_reference_answers():
    assert len(EXERCISES) >= 7
    for ex in EXERCISES:
        assert (SOLUTIONS / f"{ex}_good.py").is_file() and (SOLUTIONS / f"{ex}_wrong.py").is_file(), ex


@pytest.mark.parametrize("ex", EXERCISES)
def test_stub_scores_zero(ex):
    result = grade(ROOT / "exercises" / ex)
    assert result["max_score"] > 0 and result["score"] == 0.0
    assert all("NotImplementedError" in r["message"] for r in result["checks"])


@pytest.mark.parametrize("ex", EXERCISES)
def test_good_answer_scores_full_marks(ex):
    result = grade(ROOT / "exercises" / ex, SOLUTIONS / f"{ex}_good.py")
    assert result["score"] == result["max_score"], [r["message"] for r in result["checks"]]


@pytest.mark.parametrize("ex", EXERCISES)
def test_wrong_answer_loses_points(ex):
    result = grade(ROOT / "exercises" / ex, SOLUTIONS / f"{ex}_wrong.py")
    assert 0 < result["score"] < result["max_score"], [r["message"] for r in result["checks"]]

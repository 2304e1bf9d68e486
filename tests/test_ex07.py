"""Exercise 7 (one DLS IK step): each bug costs only the checks about it. Using lambda instead of
lambda^2 fails the step and damping checks but not the clamp (a property of the student's own
steps) nor convergence (an error below a tolerance, not the reference's iterates); forgetting the
clamp costs only the clamp."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex07_ik_step"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
GOOD = SOLUTIONS / "ex07_ik_step_good.py"


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_lambda_instead_of_lambda_squared_keeps_the_clamp_and_convergence(tmp_path):
    good = GOOD.read_text()
    needle = "damping ** 2 * torch.eye"
    assert good.count(needle) == 1
    wrong = tmp_path / "lambda.py"
    wrong.write_text(good.replace(needle, "damping * torch.eye"))
    result = grade(EX, wrong)
    rows = _by_name(result)
    assert not rows["damping lambda enters as lambda^2 I"]["passed"]
    assert "lambda squared" in rows["damping lambda enters as lambda^2 I"]["message"]
    assert rows["per-joint step clamp"]["passed"], rows["per-joint step clamp"]["message"]
    assert rows["iterating converges"]["passed"], rows["iterating converges"]["message"]


def test_forgotten_clamp_loses_only_the_clamp():
    result = grade(EX, SOLUTIONS / "ex07_ik_step_wrong.py")
    rows = _by_name(result)
    assert not rows["per-joint step clamp"]["passed"]
    assert "above its limit 0.1" in rows["per-joint step clamp"]["message"]
    assert result["score"] == result["max_score"] - rows["per-joint step clamp"]["points"]


def test_a_step_that_goes_the_wrong_way_fails_convergence_with_its_property(tmp_path):
    good = GOOD.read_text()
    needle = "e = torch.cat([target[:, :3, 3] - T[:, :3, 3],"
    assert good.count(needle) == 1
    wrong = tmp_path / "sign.py"
    wrong.write_text(good.replace(needle, "e = torch.cat([T[:, :3, 3] - target[:, :3, 3],"))
    rows = _by_name(grade(EX, wrong))
    msg = rows["iterating converges"]["message"]
    assert not rows["iterating converges"]["passed"] and "above its limit" in msg and "sign of e" in msg

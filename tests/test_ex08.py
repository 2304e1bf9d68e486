"""Exercise 8 (the sigmoid loss of SigLIP): the stub scores 0, a correct answer full marks, the
log(sigmoid) answer loses only the large-logit points, a mean over the B^2 pairs only the batch
points."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex08_sigmoid_loss"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
LARGE = "large logits stay finite"


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_stub_holds_no_solution():
    src = (EX / "student.py").read_text()
    assert src.count("raise NotImplementedError") == 1
    assert "t2f_lite" not in src.split('"""', 2)[-1]


def test_log_of_sigmoid_loses_only_the_large_logit_points():
    result = grade(EX, SOLUTIONS / "ex08_sigmoid_loss_wrong.py")
    rows = _by_name(result)
    assert not rows[LARGE]["passed"] and "NaN or infinite" in rows[LARGE]["message"]
    assert "log-sigmoid" in rows[LARGE]["message"]
    assert result["score"] == result["max_score"] - rows[LARGE]["points"]


def test_mean_over_pairs_loses_only_the_batch_checks(tmp_path):
    good = (SOLUTIONS / "ex08_sigmoid_loss_good.py").read_text()
    needle = ".sum() / len(img)"
    assert good.count(needle) == 1
    wrong = tmp_path / "mean.py"
    wrong.write_text(good.replace(needle, ".mean()"))
    rows = _by_name(grade(EX, wrong))
    assert rows["one pair: the logit exp(t') <x, y> + b"]["passed"]       # B = 1: 1/B = 1/B^2
    assert not rows["a batch: labels and normalisation"]["passed"]
    assert "divided by B, not B^2" in rows["a batch: labels and normalisation"]["message"]

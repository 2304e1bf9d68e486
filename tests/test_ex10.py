"""Exercise 10 (the heatmap BCE of eq. 14 and overfitting one batch): the stub scores 0, a correct
answer full marks, the summed (eq. 15 scale) loss loses the value and gradient points but still
overfits the batch; a loss that cannot train fails the overfitting check with its property."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex10_heatmap_bce"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
GOOD = SOLUTIONS / "ex10_heatmap_bce_good.py"
OVERFIT = "overfitting one batch"


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_stub_holds_no_solution():
    src = (EX / "student.py").read_text()
    assert src.count("raise NotImplementedError") == 2
    assert "t2f_lite" not in src.split('"""', 2)[-1]


def test_summed_loss_loses_the_scale_but_still_overfits():
    result = grade(EX, SOLUTIONS / "ex10_heatmap_bce_wrong.py")
    rows = _by_name(result)
    lost = ("heatmap_loss matches eq. 14", "heatmap_loss gradients")
    assert all(not rows[n]["passed"] for n in lost)
    assert rows[OVERFIT]["passed"] and rows["heatmap_loss is finite for confident logits"]["passed"]
    assert result["score"] == result["max_score"] - sum(rows[n]["points"] for n in lost)


def test_a_loss_that_gives_no_gradient_cannot_overfit(tmp_path):
    """A loss that is a constant (it returns 0 with requires_grad, and a value below any limit): the
    overfitting check measures how far the loss came from its start to its floor, and where the maps
    peak, so a constant fails it with its property; the targets keep their points."""
    wrong = tmp_path / "constant.py"
    wrong.write_text(GOOD.read_text() + "\n\ndef heatmap_loss(logit_pick, logit_place, gt_pick, gt_place):\n"
                     "    return torch.zeros((), requires_grad=True)\n")
    rows = _by_name(grade(EX, wrong))
    assert not rows[OVERFIT]["passed"]
    assert "gradient your loss gives the logits" in rows[OVERFIT]["message"]
    assert rows["gaussian_targets at 224"]["passed"]

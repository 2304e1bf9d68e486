"""Exercise 9 (the CUN decoder and the action): the stub scores 0, a correct answer full marks,
align_corners=True loses only the decoder's value checks; swapped u and v only the action's."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex09_cun_decoder"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
VALUES = ("phi of eqs. 9-10 matches the reference", "another grid and image size")


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_stub_holds_no_solution():
    src = (EX / "student.py").read_text()
    assert src.count("raise NotImplementedError") == 2
    assert "t2f_lite" not in src.split('"""', 2)[-1]


def test_align_corners_loses_only_the_decoder_values():
    result = grade(EX, SOLUTIONS / "ex09_cun_decoder_wrong.py")
    rows = _by_name(result)
    assert all(not rows[n]["passed"] for n in VALUES)
    assert "align_corners" in rows[VALUES[0]]["message"]
    assert result["score"] == result["max_score"] - sum(rows[n]["points"] for n in VALUES)


def test_swapped_u_and_v_lose_only_the_action(tmp_path):
    good = (SOLUTIONS / "ex09_cun_decoder_good.py").read_text()
    needle = "[(idx % w).float(), (idx // w).float()]"
    assert good.count(needle) == 1
    wrong = tmp_path / "swapped.py"
    wrong.write_text(good.replace(needle, "[(idx // w).float(), (idx % w).float()]"))
    result = grade(EX, wrong)
    rows = _by_name(result)
    action = "eqs. 9-12: Q and the argmax pixel (u, v)"
    assert not rows[action]["passed"] and "u the column" in rows[action]["message"]
    assert result["score"] == result["max_score"] - rows[action]["points"]

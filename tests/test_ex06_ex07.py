"""Exercises 6 (pixel to 3D) and 7 (DLS IK step): stub 0, correct full marks, subtly wrong loses points."""
from pathlib import Path

import pytest

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = Path(__file__).resolve().parent / "solutions"


@pytest.mark.parametrize("ex", ["ex06_pixel_to_3d", "ex07_ik_step"])
def test_stub_good_wrong(ex):
    stub = grade(ROOT / "exercises" / ex)
    assert stub["max_score"] == 10.0 and stub["score"] == 0.0
    assert all("NotImplementedError" in r["message"] for r in stub["checks"])
    good = grade(ROOT / "exercises" / ex, SOLUTIONS / f"{ex}_good.py")
    assert good["score"] == 10.0, [r["message"] for r in good["checks"]]
    wrong = grade(ROOT / "exercises" / ex, SOLUTIONS / f"{ex}_wrong.py")
    assert 0 < wrong["score"] < 10.0, [r["message"] for r in wrong["checks"]]

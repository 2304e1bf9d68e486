"""Exercise 6 (pixel to 3D): the base pose used without its inverse loses only the pixel_to_base
points; a wrong transform costs only its own check, because the pixel_to_base checks lend the
student's file the reference's pixel_to_camera and transform."""
from __future__ import annotations

from pathlib import Path

from t2f_lite.grading import grade

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "exercises" / "ex06_pixel_to_3d"
SOLUTIONS = Path(__file__).resolve().parent / "solutions"
BASE = ("pixel_to_base on the t2f_lite rig", "pixel_to_base on random extrinsics")


def _by_name(result):
    return {r["name"]: r for r in result["checks"]}


def test_uninverted_base_pose_loses_only_the_base_points():
    result = grade(EX, SOLUTIONS / "ex06_pixel_to_3d_wrong.py")
    rows = _by_name(result)
    assert all(not rows[n]["passed"] for n in BASE)
    assert "one of them inverted" in rows[BASE[1]]["message"]
    assert result["score"] == result["max_score"] - 5.0


def test_a_wrong_transform_costs_only_its_own_check(tmp_path):
    good = (SOLUTIONS / "ex06_pixel_to_3d_good.py").read_text()
    wrong = tmp_path / "transposed.py"
    wrong.write_text(good + "\n\ndef transform(T, points):\n    return points @ T[:3, :3] + T[:3, 3]   # R^T, not R\n")
    rows = _by_name(grade(EX, wrong))
    assert not rows["transform: rotate then translate"]["passed"]
    assert "row or a column" in rows["transform: rotate then translate"]["message"]
    assert all(rows[n]["passed"] for n in BASE)

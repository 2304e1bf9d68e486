"""Algorithm 1 end to end (pipeline.run), the episode folder (episode_files), the demo command line
and the errors.

The oracle stand-in (policy='oracle') runs the full chain -- render, segment, pixels, pixel to 3D,
UR5 IK trajectory, the cloth following the tool path -- with a perception module that cannot be
wrong, so a failure here is a plumbing failure. One run uses the shipped checkpoint when it exists.
"""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from t2f_lite.commands import demo as demo_command
from t2f_lite.commands.bench import parse_seeds
from t2f_lite.commands.main import main
from t2f_lite.perception.model import CHECKPOINTS
from t2f_lite.planning.planner import PlanError
from t2f_lite.robot.ur5 import UnreachableError
from t2f_lite.system import episode_files
from t2f_lite.system import pipeline as P
from video_play import assert_plays_in_chromium, decode

GARMENT_COMMANDS = {"towel": "Fold the towel in half twice", "tshirt": "Fold the T-shirt",
                    "trousers": "Fold the trousers"}


@pytest.fixture(scope="module")
def episodes():
    return {g: P.run(c, seed=3, policy="oracle") for g, c in GARMENT_COMMANDS.items()}


@pytest.mark.parametrize("garment", list(GARMENT_COMMANDS))
def test_run_end_to_end_on_each_garment(episodes, garment):
    ep = episodes[garment]
    assert ep.transcript == GARMENT_COMMANDS[garment] and ep.garment == garment and ep.task is not None
    assert len(ep.steps) == len(ep.plan) >= 2
    for s in ep.steps:
        h, w = s["rgb"].shape[:2]
        assert s["rgb"].dtype == np.uint8 and s["depth"].shape == (h, w) and s["mask"].shape == (h, w)
        assert s["mask"].sum() > 100 and s["box"] is not None
        assert s["pick_world"].shape == (3,) and s["place_base"].shape == (3,)
        tr = s["trajectory"]
        assert tr.q.shape[1] == 6 and np.isfinite(tr.q).all()
        # the tool grasps where pixel to 3D put the pick point
        closed = np.flatnonzero(tr.gripper > 0.5)
        assert np.linalg.norm(tr.tool_world[closed[0]] - s["pick_world"]) < 2e-3
        assert s["result"]["mode"] == "fold" and s["frames"]
    # the oracle through the whole chain reproduces the oracle's run
    assert ep.success is True and ep.metrics["final_mpd_m"] < 1e-3
    assert [m["success"] for m in ep.metrics["steps"]] == [True] * len(ep.steps)


def test_same_seed_same_episode(episodes):
    again = P.run(GARMENT_COMMANDS["towel"], seed=3, policy="oracle")
    assert np.array_equal(again.final.pos, episodes["towel"].final.pos)
    assert not np.array_equal(P.run(GARMENT_COMMANDS["towel"], seed=4, policy="oracle").initial.pos,
                              again.initial.pos)


def test_without_robot_the_simulator_arc_is_used():
    ep = P.run("Fold the trousers", seed=1, policy="oracle", robot=False)
    assert all(s["trajectory"] is None for s in ep.steps) and ep.success


def test_write_episode_files_exist_and_are_not_empty(episodes, tmp_path):
    files = episode_files.write_episode(episodes["tshirt"], tmp_path / "ep")
    names = {p.split("/")[-1] for p in files.values()}
    assert {"strip.png", "fold.webm", "robot.html", "episode.json", "step_1.urscript"} <= names
    for p in files.values():
        assert (tmp_path / "ep" / p.split("/")[-1]).stat().st_size > 0
    rec = json.loads((tmp_path / "ep" / "episode.json").read_text())
    assert rec["transcript"] == "Fold the T-shirt" and rec["success"] is True
    assert len(rec["steps"]) == 3 and len(rec["steps"][0]["trajectory"]["q_rad"][0]) == 6
    assert "movej(" in (tmp_path / "ep" / "step_1.urscript").read_text()
    assert not list((tmp_path / "ep").glob(".*"))  # no temporary files left behind


def test_episode_video_decodes_and_plays_in_chromium(episodes, tmp_path):
    ep = episodes["towel"]
    files = episode_files.write_episode(ep, tmp_path / "ep", html=False)
    frames = episode_files.fold_frames(ep)
    assert files["video"].endswith("fold.webm")
    n, size = decode(files["video"])
    assert (n, size) == (len(frames), frames[0].shape[:2])
    res = assert_plays_in_chromium(files["video"], size)   # skipped where Chromium is absent
    assert res["duration"] == pytest.approx(len(frames) / 12, abs=0.2)


def test_unknown_command_is_a_plan_error():
    with pytest.raises(PlanError, match="cannot fold a jacket"):
        P.run("Fold the jacket", policy="oracle")


def test_missing_audio_is_a_clear_error(tmp_path):
    from t2f_lite.system import asr

    with pytest.raises(FileNotFoundError, match="audio file not found"):
        asr.hear(tmp_path / "missing.wav")


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="seed"):
        P.run("Fold the T-shirt", seed=-1, policy="oracle")
    with pytest.raises(ValueError, match="policy must be"):
        P.run("Fold the T-shirt", policy="random")


def test_unreachable_point_is_a_clear_error():
    def corners(rgb, depth, instruction):  # the far image corners: beyond the UR5's reach
        return (0.0, 0.0), (223.0, 223.0)

    with pytest.raises(UnreachableError, match="step 1"):
        P.run("Fold the towel in half twice", policy=corners)


@pytest.mark.skipif(shutil.which("espeak-ng") is None and not os.environ.get("CI"),
                    reason="espeak-ng is not installed (CI installs it, and there the test runs)")
def test_spoken_command_round_trip(tmp_path):
    from t2f_lite.system import asr

    wav = asr.say("Fold the trousers", tmp_path / "cmd.wav")
    heard = asr.hear(wav, yes=True)
    ep = P.run(heard.command, seed=0, policy="oracle", speech=heard)
    assert ep.transcript == "Fold the trousers" and ep.input.endswith("cmd.wav")
    assert ep.speech["confidence"] == heard.confidence and ep.heard == heard.heard
    with pytest.raises(ValueError, match="hear it first"):
        P.run(str(wav), policy="oracle")


def test_run_checks_its_arguments_before_any_work(monkeypatch):
    def no_planning(*args, **kwargs):
        raise AssertionError("planned before checking the arguments")

    monkeypatch.setattr(P.planner, "plan", no_planning)
    for kwargs, message in (({"garment": "coat"}, "unknown garment 'coat'; allowed: towel, tshirt, trousers"),
                            ({"seed": -1}, "seed must be a non-negative integer"),
                            ({"size": 0}, "size must be an integer"),
                            ({"policy": "human"}, "policy must be 'oracle' or a callable")):
        with pytest.raises(ValueError, match=message):
            P.run("Fold the T-shirt", **kwargs)
    with pytest.raises(ValueError, match="speech must be the asr.Heard"):
        P.run("Fold the T-shirt", policy="oracle", speech={"command": "Fold the T-shirt"})


def test_a_plan_for_another_garment_is_refused_naming_both():
    with pytest.raises(ValueError, match="folds the T-shirt, but the garment on the table is the towel"):
        P.run("Fold the T-shirt", garment="towel", policy="oracle")


def test_shipped_model_runs_the_pipeline_with_heatmaps():
    assert CHECKPOINTS["full"].is_file(), f"the shipped checkpoint {CHECKPOINTS['full']} is missing"
    ep = P.run("Fold the T-shirt", seed=0)                 # the default: the full checkpoint
    assert ep.policy == "model" and ep.metrics is not None
    for s in ep.steps:
        assert s["heat_pick"].shape == s["rgb"].shape[:2] and 0 <= s["heat_place"].min() <= s["heat_place"].max() <= 1


def test_demo_cli_json_line(tmp_path, capsys):
    rc = demo_command.main(["Fold the trousers", "--seed", "2", "--out", str(tmp_path / "d"), "--policy", "oracle",
                "--json", "--no-html"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and any(line.startswith("  1. Grasp") for line in lines)
    last = json.loads(lines[-1])
    assert last["success"] is True and last["elapsed_s"] > 0 and last["plan"]
    assert (tmp_path / "d" / "strip.png").stat().st_size > 0 and not (tmp_path / "d" / "robot.html").exists()


def test_demo_cli_errors(tmp_path, capsys):
    assert demo_command.main(["Fold the jacket", "--policy", "oracle", "--out", str(tmp_path)]) == 2
    assert "error:" in capsys.readouterr().err
    (tmp_path / "file.txt").write_text("x")
    assert demo_command.main(["Fold the towel", "--policy", "oracle", "--out", str(tmp_path / "file.txt" / "d")]) == 2
    assert "cannot write the episode folder" in capsys.readouterr().err
    assert demo_command.main(["--audio", str(tmp_path / "file.txt"), "--policy", "oracle", "--out", str(tmp_path)]) == 2
    assert "--audio takes a .wav file" in capsys.readouterr().err
    assert demo_command.main(["--audio", str(tmp_path / "none.wav"), "--policy", "oracle", "--out", str(tmp_path)]) == 2


def test_bench_demo_options(tmp_path, capsys):
    """`bench demo --seeds ... --checkpoint ...`: the seeds and checkpoint asked for, clear errors."""
    assert parse_seeds("10-12") == (10, 11, 12) and parse_seeds("0,3,5") == (0, 3, 5)
    for bad in ("5-3", "x", "-1", "2,2", ""):
        with pytest.raises(ValueError, match="--seeds must be"):
            parse_seeds(bad)
    assert main(["bench", "demo", "--seeds", "1-0"]) == 2
    assert main(["bench", "demo", "--checkpoint", str(tmp_path / "none.pt")]) == 2
    assert "no perception checkpoint" in capsys.readouterr().err
    assert main(["bench", "sim", "--seeds", "3"]) == 2
    assert "unrecognized arguments: --seeds 3" in capsys.readouterr().err
    assert main(["bench", "demo", "--seeds", "4", "--checkpoint", "benchmark"]) == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert figures["seeds"] == [4] and "benchmark" in figures["policy"]
    assert all(set(row) == {"listed", "other"} and all(set(r) == {"4"} for r in row.values())
               for row in figures["success_table"].values())
    listed = figures["successes"]["listed"]
    assert listed["of"] == 5 and listed["total"] == sum(listed["per_task"].values())
    assert all(v["listed"]["plan_task"] == t for t, v in figures["per_task"].items())


def test_every_plan_is_scored_against_the_expert():
    """An open command's plan (no task's) is scored like a task's: the expert executes the same
    sub-tasks from the same start; the task is recognised from the plan, not the wording."""
    def backend(messages):                      # a planner that writes one open sub-task
        return "Plan:\n1. Grasp the left sleeve of the T-shirt and place it to the centre"

    ep = P.run("whatever you like", seed=2, policy="oracle", backend=backend, robot=False)
    assert ep.task is None and ep.garment == "tshirt" and len(ep.metrics["steps"]) == 1
    assert ep.success is True and ep.metrics["final_mpd_m"] < 1e-3
    plan = [f"Grasp the {a} of the towel and place it to the {b}"
            for a, b in (("top left corner", "bottom left corner"), ("bottom right corner", "bottom left corner"))]
    as_dsf = P.run("x", seed=2, policy="oracle", robot=False, backend=lambda m: "Plan:\n" + "\n".join(plan))
    assert as_dsf.task == "DSF" and as_dsf.success is True
    steps = P.plan_steps(plan)[1]
    assert P.task_of_plan("towel", steps) == "DSF" and P.task_of_plan("towel", steps[:1]) is None
    wrong = P.run("x", seed=2, policy=lambda rgb, depth, text: ((112, 112), (112, 112)), robot=False,
                  backend=lambda m: "Plan:\n" + plan[0])
    assert wrong.success is False and wrong.metrics["final_mpd_m"] > 0.0125

"""Planning success verified in simulation (table IV in miniature): the rule-based planner's measured
score on the seen, unseen, open and everyday splits, the verifier tells right plans from wrong ones
(equivalent plans count), the open and everyday commands lists, the JSON-lines files and the command
line."""
from __future__ import annotations

import json

import pytest

from t2f_lite.commands.main import main as cli_main
from t2f_lite.data import language
from t2f_lite.data.tasks import TASKS, SubTask
from t2f_lite.experiments.planner_eval import (
    EVERYDAY_KINDS,
    OPEN_KINDS,
    evaluate_planner,
    everyday_table,
    final_state,
    grade_commands,
    grade_everyday,
    grade_open,
    ground,
    markdown,
    open_table,
    read_commands,
    read_everyday_commands,
    read_open_commands,
    verify_plan,
)
from t2f_lite.planning import planner
from t2f_lite.sim.garments import GARMENT_KINDS
from t2f_lite.sim.metrics import SUCCESS_MPD_M, mpd


def test_rule_based_meets_the_target():
    result = evaluate_planner()
    assert list(result) == ["seen", "unseen", "open", "everyday"]
    for split in ("seen", "unseen"):
        assert list(result[split]) == [*TASKS, "avg"]
    assert list(result["open"]) == [*OPEN_KINDS, *GARMENT_KINDS, "none", "avg"]
    assert list(result["everyday"]) == [*EVERYDAY_KINDS, *GARMENT_KINDS, "none", "avg"]
    assert result["seen"]["avg"] == 100.0
    assert result["unseen"]["avg"] >= 95.0
    assert result["open"]["avg"] >= 95.0
    assert result["everyday"]["avg"] >= 95.0


def test_ground_is_the_oracle_grounding():
    steps = ground(planner.task_subtasks("TSF"), "tshirt")
    assert steps == tuple(SubTask(s.pick, s.place, 1.0) for s in TASKS["TSF"].steps)


@pytest.mark.parametrize("task", list(TASKS))
def test_verifier_accepts_the_plan_and_rejects_wrong_ones(task):
    good = planner.task_subtasks(task)
    r = verify_plan(good, task)
    assert r["ok"] and r["mpd"] < 1e-6
    missing_first = verify_plan(good[1:], task)
    assert not missing_first["ok"] and missing_first["mpd"] > 0.0125
    g = TASKS[task].garment
    mirror = [language.instruction(s.pick, s.place, g) for s in TASKS[task].variants[0]]
    assert not verify_plan(mirror, task)["ok"]
    assert not verify_plan([], task)["ok"]


def test_verifier_rejects_another_tasks_plan_and_garment():
    assert not verify_plan(planner.task_subtasks("DSF"), "DTF")["ok"]
    r = verify_plan(planner.task_subtasks("TSF"), "DSF")
    assert not r["ok"] and r["mpd"] is None and "towel" in r["error"]


def test_scores_follow_the_backend():
    always_dsf = lambda messages: planner.format_answer("always", planner.task_subtasks("DSF"))  # noqa: E731
    result = evaluate_planner(always_dsf)
    assert result["seen"]["DSF"] == result["unseen"]["DSF"] == 100.0
    assert all(result[s][t] == 0.0 for s in ("seen", "unseen") for t in ("DTF", "FCIF", "TSF", "TF"))
    # on the open split the canned plan is right only where a command asks for it (the list holds two
    # double straight folds); a plan for the wrong garment fails validation, which counts as a refusal
    assert result["open"]["single"] == result["open"]["plural"] == 0.0 and result["open"]["avg"] < 20.0
    assert result["seen"]["avg"] == 20.0
    refuse = lambda messages: "CANNOT: no"  # noqa: E731
    assert evaluate_planner(refuse, [("TF", "Fold the pants")]) == {"all": {"TF": 0.0, "avg": 0.0}}
    records = grade_commands([("TF", "Fold the pants")], backend=refuse)
    assert records[0]["plan"] is None and "PlanError" in records[0]["error"]


def test_commands_and_seeds():
    pairs = [{"command": "fold the jeans", "task": "TF"}, {"command": "fold the towel in quarters", "task": "DSF"},
             {"command": "Fold the jacket", "task": "DSF"}]
    assert evaluate_planner(commands=pairs) == {"all": {"DSF": 50.0, "TF": 100.0, "avg": 75.0}}
    records = grade_commands([("TF", "fold the jeans")], seeds=(0, 1))
    assert [r["seed"] for r in records] == [0, 1] and all(r["ok"] for r in records)
    with pytest.raises(ValueError, match="unknown task"):
        evaluate_planner(commands=[("XYZ", "Fold it")])
    with pytest.raises(ValueError):
        evaluate_planner(commands=[])


def test_read_commands(tmp_path):
    f = tmp_path / "c.jsonl"
    f.write_text('{"command": "fold the jeans", "task": "TF"}\n\n{"command": "Fold the shirt", "task": "TSF"}\n')
    assert read_commands(f) == [("TF", "fold the jeans"), ("TSF", "Fold the shirt")]
    for body, needle in [('{"command": "a", "task": "TF"}\n{"command": "b", "task": "TF"\n', "line 2: not JSON"),
                         ('{"command": "a", "task": "XX"}\n', "line 1: \"task\" must be one of"),
                         ('{"task": "TF"}\n', "line 1: \"command\""),
                         ('["Fold", "TF"]\n', "line 1: expected a JSON object"),
                         ("\n\n", "holds no commands")]:
        f.write_text(body)
        with pytest.raises(ValueError, match=needle.replace("(", r"\(")):
            read_commands(f)
    with pytest.raises(ValueError, match="not found"):
        read_commands(tmp_path / "missing.jsonl")


def test_cli(tmp_path, capsys):
    assert cli_main(["eval-planner", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["seen"]["avg"] == 100.0 and result["unseen"]["avg"] >= 95.0
    assert result["open"]["avg"] >= 95.0 and result["everyday"]["avg"] >= 95.0
    assert cli_main(["eval-planner"]) == 0
    table = capsys.readouterr().out
    assert "| open | " in table and "| everyday | " in table
    assert max(line.count("|") - 1 for line in table.splitlines()) <= 8  # no table wider than 8 columns
    f = tmp_path / "c.jsonl"
    f.write_text('{"command": "fold the jeans", "task": "TF"}\n{"command": "Fold the jacket", "task": "TSF"}\n')
    assert cli_main(["eval-planner", "--commands", str(f), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"all": {"TSF": 0.0, "TF": 100.0, "avg": 50.0}}
    assert cli_main(["eval-planner", "--commands", str(f)]) == 0
    table = capsys.readouterr().out
    assert table.startswith("| split | TSF | TF | avg |") and "| all | 0.0 | 100.0 | 50.0 |" in table
    f.write_text('{"command": "fold the jeans", "task": "TF"}\nnot json\n')
    assert cli_main(["eval-planner", "--commands", str(f), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "line 2" in captured.err


# --- the open split -------------------------------------------------------------------------------

def test_the_open_list():
    rows = read_open_commands()
    assert len(rows) >= 60 and len({r["command"] for r in rows}) == len(rows)
    for kind in OPEN_KINDS:
        assert sum(r["kind"] == kind for r in rows) >= 10, kind
    for g in GARMENT_KINDS:
        assert sum(r["garment"] == g and r["plan"] is not None for r in rows) >= 15, g
    for r in rows:
        assert (r["plan"] is None) == (r["kind"] == "refuse"), r["command"]
        for other in r.get("equivalent", []):  # the list's equivalent plans end where the intended one does
            d = mpd(final_state(r["garment"], other), final_state(r["garment"], r["plan"]))
            assert d < SUCCESS_MPD_M, (r["command"], other, d)


def _answering(steps, garment):
    return lambda messages: planner.format_answer("as told", [language.instruction(p, q, garment) for p, q in steps])


def test_open_scoring_counts_right_and_equivalent_plans_not_wrong_ones():
    row = {"command": "Fold the towel in half from left to right", "garment": "towel", "kind": "direction",
           "plan": [("left_middle", "right_middle")]}
    refuse = {"command": "Fold the jacket", "garment": None, "kind": "refuse", "plan": None}
    for steps, ok in [([("left_middle", "right_middle")], True),   # the intended plan
                      ([("bottom_left", "bottom_right")], True),   # another plan, same final state
                      ([("right_middle", "left_middle")], False),  # the mirror fold
                      ([("left_middle", "centre")], False)]:       # only a quarter
        rec = grade_open([row, refuse], backend=_answering(steps, "towel"))
        assert rec[0]["ok"] is ok and (rec[0]["mpd"] < SUCCESS_MPD_M) is ok, steps
        assert rec[1]["ok"] is False and "should be refused" in rec[1]["error"]
    unnamed = dict(row, command="fold it in half from left to right")  # names no garment
    tshirt_plan = grade_open([unnamed], backend=_answering([("left_sleeve", "right_sleeve")], "tshirt"))[0]
    assert not tshirt_plan["ok"] and "cannot ground" in tshirt_plan["error"]
    refused = grade_open([row, refuse], backend=lambda messages: "CANNOT: no")
    assert [r["ok"] for r in refused] == [False, True] and "PlanError" in refused[0]["error"]
    assert open_table(refused) == {"direction": 0.0, "refuse": 100.0, "towel": 0.0, "none": 100.0, "avg": 50.0}
    assert [r["seed"] for r in grade_open([row], seeds=(0, 1))] == [0, 1]


def test_open_failures_are_listed_by_command():
    records = grade_open(read_open_commands())
    failed = [r["command"] for r in records if not r["ok"]]
    assert len(failed) <= 0.05 * len(records), failed
    assert "| open |" in markdown({"open": open_table(records)})


def test_read_open_commands_errors(tmp_path):
    f = tmp_path / "open.jsonl"
    for body, needle in [('{"command": "x", "garment": "towel", "kind": "odd", "plan": null}', "kind"),
                         ('{"command": "x", "garment": "hat", "kind": "single", "plan": null}', "garment"),
                         ('{"command": "x", "garment": "towel", "kind": "single", "plan": [["left_sleeve", "centre"]]}',
                          "not a \\[pick, place\\] pair"),
                         ('{"command": "x", "garment": null, "kind": "single", "plan": [["centre", "top_left"]]}',
                          "needs its"),
                         ("not json", "line 1: not JSON"), ("", "holds no open commands")]:
        f.write_text(body + "\n")
        with pytest.raises(ValueError, match=needle):
            read_open_commands(f)
    with pytest.raises(ValueError, match="not found"):
        read_open_commands(tmp_path / "missing.jsonl")


# --- the everyday split ---------------------------------------------------------------------------

def test_the_everyday_list():
    rows = read_everyday_commands()
    assert len(rows) >= 80 and len({r["command"].lower() for r in rows}) == len(rows)
    for kind in EVERYDAY_KINDS:
        assert sum(r["kind"] == kind for r in rows) >= 4, kind
    for g in GARMENT_KINDS:
        assert sum(r["garment"] == g and r["plan"] is not None for r in rows) >= 12, g
    known = {c.lower() for _, c in language.commands("all")} | {r["command"].lower() for r in read_open_commands()}
    new = [r for r in rows if r["command"].lower() not in known]
    assert len(new) >= 0.85 * len(rows)  # written as people say them: a few are the tasks' own phrasings
    for r in rows:
        assert (r["plan"] is None) == (r["kind"] == "refuse"), r["command"]
        assert r["plan"] is not None or r["names"], r["command"]


def test_everyday_scoring_counts_the_meant_and_accepted_plans_the_note_and_the_reason():
    row = {"command": "Fold the towel in half", "garment": "towel", "kind": "one", "note": True,
           "plan": [("left_middle", "right_middle")], "accept": [[("top_middle", "bottom_middle")]]}
    refuse = {"command": "Fold the towel into thirds", "garment": "towel", "kind": "refuse", "plan": None,
              "names": "third"}

    def answering(steps, notes):
        return lambda messages: planner.format_answer(
            "as told", [language.instruction(p, q, "towel") for p, q in steps], notes)
    for steps, notes, ok in [([("left_middle", "right_middle")], ["folding from left to right"], True),
                             ([("top_left", "top_right")], ["folding from left to right"], True),  # same state
                             ([("top_middle", "bottom_middle")], ["folding from top to bottom"], True),  # accepted
                             ([("left_middle", "right_middle")], [], False),  # the choice not said
                             ([("top_left", "bottom_right")], ["a triangle"], False)]:  # another fold
        rec = grade_everyday([row, refuse], backend=answering(steps, notes))
        assert rec[0]["ok"] is ok, (steps, notes, rec[0])
        assert rec[0]["notes"] == notes
        assert rec[1]["ok"] is False and "should be refused" in rec[1]["error"]
    why = grade_everyday([row, refuse], backend=lambda messages: "CANNOT: I do not fold in thirds")
    assert [r["ok"] for r in why] == [False, True]
    vague = grade_everyday([refuse], backend=lambda messages: "CANNOT: no")[0]
    assert not vague["ok"] and "does not name 'third'" in vague["error"]
    assert everyday_table(why) == {"one": 0.0, "refuse": 100.0, "towel": 50.0, "avg": 50.0}


def test_everyday_failures_are_listed_by_command():
    records = grade_everyday(read_everyday_commands())
    failed = [(r["command"], r["error"]) for r in records if not r["ok"]]
    assert not failed, failed
    assert "| everyday |" in markdown({"everyday": everyday_table(records)})


def test_read_everyday_commands_errors(tmp_path):
    f = tmp_path / "everyday.jsonl"
    for body, needle in [('{"command": "x", "garment": "towel", "kind": "odd", "plan": null}', "kind"),
                         ('{"command": "x", "garment": "towel", "kind": "one", "plan": null}', "refuse"),
                         ('{"command": "x", "garment": "towel", "kind": "refuse", "plan": null}', "names"),
                         ('{"command": "x", "garment": "towel", "kind": "one", "plan": [["centre", "top_left"]], '
                          '"accept": [[["left_leg", "centre"]]]}', "not a \\[pick, place\\] pair"),
                         ("", "holds no everyday commands")]:
        f.write_text(body + "\n")
        with pytest.raises(ValueError, match=needle):
            read_everyday_commands(f)

"""The offline planner's grammar (section III-B; planning/grammar.py, planning/rules.py): every
construction the rules compose, on development sentences written for these tests (the open list of
experiments/open_commands.jsonl is the test set and is not used here), plural parts, sequences,
refusals and their messages, the garment implied by its parts, that a command naming parts is
never replaced by a task's canned plan, and the whole folds of commands that name no part: count
words, task names, stated defaults with their notes, figure 2 (the everyday list of
experiments/everyday_commands.jsonl is a test set too and is not used here)."""
from __future__ import annotations

import numpy as np
import pytest

from t2f_lite.data import language
from t2f_lite.data.tasks import TASKS, SubTask, Task, run_oracle
from t2f_lite.experiments.planner_eval import final_state
from t2f_lite.planning import grammar, layout
from t2f_lite.planning.planner import PlanError, build_prompt, describe_scene, plan, rule_based, task_subtasks
from t2f_lite.sim.cloth import keypoint_xy, make_garment
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names
from t2f_lite.sim.metrics import SUCCESS_MPD_M, mpd


def steps(command: str, scene: str | None = None) -> list[tuple[str, str]]:
    return [language.parse_instruction(s) for s in plan(command, scene=scene)]


def refusal(command: str) -> str:
    with pytest.raises(PlanError) as info:
        plan(command)
    assert info.value.refused
    return str(info.value)


@pytest.mark.parametrize("command, want", [
    # single folds naming parts: fold / bring / move / put X to / onto / over / into Y, fold X in
    ("Take the top right corner of the towel and put it on the bottom left corner", [("top_right", "bottom_left")]),
    ("grab the left sleeve and bring it to the middle of the shirt", [("left_sleeve", "centre")]),
    ("Lift the bottom hem of the T-shirt and place it on the collar", [("bottom_middle", "collar")]),
    ("move the lower left corner of the rag over the upper right corner", [("bottom_left", "top_right")]),
    ("fold the towel's top left corner into its centre", [("top_left", "centre")]),
    ("Fold the shirt's right sleeve in", [("right_sleeve", "centre")]),
    ("fold the left knee of the jeans onto the right knee", [("left_knee", "right_knee")]),
    ("fold the left leg onto the other", [("left_leg", "right_leg")]),
    ("fold the sleeve on the left in", [("left_sleeve", "centre")]),
    ("put the corner at the bottom right of the cloth on the centre", [("bottom_right", "centre")]),
    ("fold the left sleeve of the shirt across to the right sleeve", [("left_sleeve", "right_sleeve")]),
    ("lay the right sleeve of the tee across its chest", [("right_sleeve", "centre")]),     # the chest: the centre
    # directions
    ("fold the cloth in half top to bottom", [("top_left", "bottom_left")]),
    ("fold the towel left to right", [("top_left", "top_right")]),
    ("Fold the towel in half from the top down", [("top_left", "bottom_left")]),
    ("fold the right side of the towel onto the left side", [("top_right", "top_left")]),
    ("fold the top half of the towel down over the bottom half", [("top_left", "bottom_left")]),
    ("bring the bottom half of the shirt up to the top", [("bottom_middle", "collar")]),
    ("fold the upper edge of the towel down to the centre", [("top_left", "left_middle")]),
    ("fold the tee shirt in half from right to left", [("right_sleeve", "left_sleeve")]),
    ("fold the jeans in half, left over right", [("left_waist", "right_waist"), ("left_leg", "right_leg")]),
    ("fold the slacks in half from the bottom up", [("right_leg", "right_waist"), ("left_leg", "left_waist")]),
    ("fold the pants in half from top to bottom", [("left_waist", "left_leg"), ("right_waist", "right_leg")]),
    ("fold the trousers from the top down", [("left_waist", "left_leg"), ("right_waist", "right_leg")]),
    ("fold the waistband of the slacks down to the knees", [("left_waist", "left_knee"), ("right_waist", "right_knee")]),
    ("fold the bottom of the shirt up", [("bottom_middle", "collar")]),
    ("fold the left leg of the trousers up", [("left_leg", "left_waist")]),
    ("Fold the towel in half diagonally from the bottom left corner to the top right corner",
     [("bottom_left", "top_right")]),
    # plural and quantified parts, in the order said, else the task library's order
    ("Fold each sleeve of the shirt to the centre", [("right_sleeve", "centre"), ("left_sleeve", "centre")]),
    ("Fold the left and right sleeves in", [("left_sleeve", "centre"), ("right_sleeve", "centre")]),
    ("fold all the corners of the napkin in", [("top_left", "centre"), ("top_right", "centre"),
                                               ("bottom_right", "centre"), ("bottom_left", "centre")]),
    ("fold both right corners of the towel to the middle", [("top_right", "centre"), ("bottom_right", "centre")]),
    ("fold both knees of the trousers to the crotch", [("left_knee", "crotch"), ("right_knee", "crotch")]),
    ("bring both legs of the jeans up to the knees", [("left_leg", "left_knee"), ("right_leg", "right_knee")]),
    ("fold the bottoms of the slacks up to the knees", [("left_leg", "left_knee"), ("right_leg", "right_knee")]),
    ("fold the bottom right corner of the cloth to the left", [("bottom_right", "bottom_left")]),  # straight across
    ("Fold the left edge and the right edge of the towel to the centre",
     [("top_left", "top_middle"), ("top_right", "top_middle")]),
    ("fold the legs of the pants together", [("left_leg", "right_leg")]),
    # sequences: then, and then, after that, first ... then, commas, ";", "and" before a verb
    ("fold the left sleeve in, the right sleeve in, and then fold the bottom up to the collar",
     [("left_sleeve", "centre"), ("right_sleeve", "centre"), ("bottom_middle", "collar")]),
    ("fold the left sleeve in; fold the right sleeve in; fold the bottom up",
     [("left_sleeve", "centre"), ("right_sleeve", "centre"), ("bottom_middle", "collar")]),
    ("Fold the right leg over the left leg and after that fold the left cuff up to the left waist",
     [("right_leg", "left_leg"), ("left_leg", "left_waist")]),
    ("first the left corner at the top to the centre, then the right top corner",
     [("top_left", "centre"), ("top_right", "centre")]),
    ("fold the towel from right to left and then from bottom to top",
     [("top_right", "top_left"), ("bottom_left", "top_left")]),
    ("fold the left sleeve to the centre and the right sleeve to the centre",
     [("left_sleeve", "centre"), ("right_sleeve", "centre")]),
    ("pick up the left sleeve of the shirt and put it on the centre", [("left_sleeve", "centre")]),
    ("fold the towel in quarters by folding it in half from top to bottom and then from left to right",
     [("top_left", "bottom_left"), ("bottom_left", "bottom_right")]),
    ("fold the left sleeve in then the right one", [("left_sleeve", "centre"), ("right_sleeve", "centre")]),
])
def test_constructions(command, want):
    assert steps(command) == want


@pytest.mark.parametrize("command, want, note", [
    # parts an earlier fold laid on each other are one stack, folded once at the part beneath
    ("fold the left leg of the jeans onto the right leg, then fold the legs up to the waist",
     [("left_leg", "right_leg"), ("right_leg", "right_waist")], "the left leg lies on the right leg"),
    ("fold the right leg of the slacks over the left one and then fold them up to the waistband",
     [("right_leg", "left_leg"), ("left_leg", "left_waist")], "the right leg lies on the left leg"),
    ("fold the chinos in half lengthwise, then bring both legs up to the waist",
     [("left_waist", "right_waist"), ("left_leg", "right_leg"), ("right_leg", "right_waist")],
     "the left leg lies on the right leg"),
    ("fold the top left corner of the napkin to the bottom left corner, then fold both right corners to the "
     "bottom left corner", [("top_left", "bottom_left"), ("bottom_right", "bottom_left")],
     "the top right corner lies on the bottom right corner"),
    # parts still apart fold one by one, and a part named alone stays alone
    ("fold the left sleeve of the tee in, then fold both sleeves to the collar",
     [("left_sleeve", "centre"), ("right_sleeve", "collar"), ("left_sleeve", "collar")], None),
    ("fold the left leg of the jeans onto the right leg, then fold the left leg up to the right waist",
     [("left_leg", "right_leg"), ("left_leg", "right_waist")], None),
    # one step of a fold that lays the next part on its place already: that part is not folded again
    ("fold the right corners of the napkin over to the left", [("top_right", "top_left")],
     "folding the top right corner onto the top left corner already lays the bottom right corner on the bottom "
     "left corner"),
])
def test_a_stack_folds_as_one(command, want, note):
    got = plan(command)
    assert [language.parse_instruction(s) for s in got] == want
    said = [n for n in got.notes if " on the " in n and ("moves them together" in n or "already lays" in n)]
    assert (said[0].startswith(note) if note else not said), got.notes


def test_the_planners_picture_folds_what_the_grasp_holds():
    """layout.py: the trousers fold's first step lays the left half on the right; a leg folded up to
    its knee takes its own hem only, so the other leg is still there to fold."""
    after = layout.fold(layout.flat("trousers"), "left_leg", "right_leg")
    assert layout.stacks(after, ["left_leg", "right_leg", "left_waist"]) == [["right_leg", "left_leg"], ["left_waist"]]
    after = layout.fold(layout.flat("trousers"), "left_leg", "left_knee")
    assert layout.lies_on(after, "left_leg", "left_knee") and not layout.lies_on(after, "right_leg", "right_knee")
    assert steps("fold both cuffs of the slacks up to the knees") == [("left_leg", "left_knee"),
                                                                      ("right_leg", "right_knee")]


def test_the_picture_is_folded_only_for_a_fold_of_several_parts(monkeypatch):
    """layout.after runs the simulator only where unstack needs it: never for folds of one part each
    (a spoken command plans many candidate transcripts), once for the first fold before a plural."""
    calls = []
    real = layout.fold
    monkeypatch.setattr(layout, "fold", lambda state, pick, place: calls.append((pick, place)) or real(state, pick, place))
    layout.after.cache_clear()
    plan("fold the left sleeve of the tee to the centre, then fold the bottom up to the collar")
    assert calls == []
    plan("fold the left leg of the jeans onto the right leg, then fold the legs up to the waist")
    assert calls == [("left_leg", "right_leg")]
    layout.after.cache_clear()


def test_the_papers_examples():
    # section I: "Fold the sleeve towards the inner of the T-Shirt" -> both sleeves in
    assert steps("Fold the sleeve towards the inner of the T-Shirt") == [("right_sleeve", "centre"),
                                                                         ("left_sleeve", "centre")]
    # figure 2: "Fold the Trousers in half from left to right" -> two atomic actions, the left waist
    # onto the right waist, then the left leg onto the right leg; the expert executing them lays the
    # left half of the trousers onto the right half (the same final state as the trousers fold's first
    # step; in this simulator the waist step already carries the leg along)
    fig2 = steps("Fold the Trousers in half from left to right")
    assert fig2 == [("left_waist", "right_waist"), ("left_leg", "right_leg")]
    states = run_oracle(Task("fig2", "trousers", "figure 2", ()), cloth=make_garment("trousers", 0),
                        steps=tuple(SubTask(p, q) for p, q in fig2))
    first, last = states[0], states[-1]
    for left, right in [("left_waist", "right_waist"), ("left_leg", "right_leg")]:
        assert np.linalg.norm(keypoint_xy(last, left) - keypoint_xy(last, right)) < 0.01
        assert np.linalg.norm(keypoint_xy(last, right) - keypoint_xy(first, right)) < 0.01  # the right half stays
    assert mpd(final_state("trousers", fig2), final_state("trousers", [("left_leg", "right_leg")])) < SUCCESS_MPD_M


def test_garment_from_its_parts_or_the_scene():
    assert steps("fold both sleeves in") == [("right_sleeve", "centre"), ("left_sleeve", "centre")]
    assert steps("Fold both legs up to the waist") == [("left_leg", "left_waist"), ("right_leg", "right_waist")]
    assert grammar.detect_garment("fold both sleeves in") == "tshirt"
    assert grammar.detect_garment("bring the bottom left corner to the centre") is None  # towel or T-shirt
    assert steps("fold it in half from left to right", scene=describe_scene("trousers")) == [
        ("left_waist", "right_waist"), ("left_leg", "right_leg")]
    assert steps("fold the bottom up", scene=describe_scene("tshirt")) == [("bottom_middle", "collar")]
    # parts of both a towel and a T-shirt, no garment named: the first garment that has them, said so
    text = planner_text("fold the bottom left corner to the centre")
    assert "No garment is named; the parts are those of a towel" in text


def planner_text(command: str) -> str:
    return rule_based(build_prompt(command))


def test_never_replaced_by_a_canned_plan():
    named = {"Fold the left sleeve of the T-shirt to the centre": [("left_sleeve", "centre")],
             "Fold the bottom of the T-shirt up to the collar": [("bottom_middle", "collar")],
             "Fold the right leg of the pants onto the left leg": [("right_leg", "left_leg")],
             "Fold the top right corner of the towel to the bottom left corner": [("top_right", "bottom_left")]}
    for command, want in named.items():
        got = steps(command)
        assert got == want
        assert all(plan(command) != task_subtasks(t) for t in TASKS)
    assert "has no left leg" in refusal("Fold the left leg of the T-shirt to the collar")


def test_whole_tasks_stay_macros_and_mixed_commands_use_them_only_when_they_agree():
    for task, command in language.commands("all"):
        assert plan(command) == task_subtasks(task), command
    assert plan("Fold the jeans in half from left to right, then fold them in half again") == task_subtasks("TF")
    assert plan("fold the sleeves of the tee in and then fold it in half") == task_subtasks("TSF")
    # TSF starts with the right sleeve: not the task, but "fold it in half" the T-shirt's default way
    got = plan("Fold the left sleeve in, then fold it in half")
    assert steps("Fold the left sleeve in, then fold it in half") == [("left_sleeve", "centre"), ("bottom_middle", "collar")]
    assert got.notes == ["'fold it in half': folding from bottom to top"]
    msg = refusal("Fold the left sleeve in, then fold it into a triangle")
    assert "'fold it into a triangle' does not say which fold" in msg


@pytest.mark.parametrize("command, needles", [
    ("Fold the left sleeve of the towel to the centre", ["a towel has no left sleeve", "its parts: top left corner"]),
    ("bring the collar of the jeans down", ["trousers have no collar", "left waist"]),
    ("fold the crotch of the tee to the collar", ["a T-shirt has no crotch", "left sleeve"]),
    ("fold the top left corner of the towel to its chest", ["a towel has no chest", "its parts:"]),
    ("fold the pocket of the shirt to the centre", ["a T-shirt has no pocket", "its parts:"]),
    ("fold the left sleeve onto the left leg", ["no one garment has all the parts named",
                                                "a T-shirt has no left leg"]),
    ("Fold the coat in half", ["I cannot fold a coat", "a towel, a T-shirt and trousers"]),
    ("fold the shorts", ["I cannot fold shorts"]),
    ("Roll the towel", ["not roll them"]),
    ("good morning", ["does not ask for a fold"]),
    ("put the shirt in the box", ["'box' is not a part of a garment"]),
    ("fold the bottom right corner of the towel onto the bottom right corner", ["onto itself"]),
    ("Fold the corner of the towel to the centre", ["could be any of", "say which"]),
    ("fold both corners of the towel in", ["has 4 of them here, not 2"]),
    ("fold the left knee of the jeans", ["does not say where the left knee goes"]),
    ("fold the top left corner of the towel over", ["'over' does not say where the top left corner goes"]),
    ("fold the towel and the shirt in half", ["one garment at a time"]),
])
def test_refusals_name_the_problem_and_what_is_allowed(command, needles):
    msg = refusal(command)
    for needle in needles:
        assert needle in msg, (needle, msg)
    assert "I can do: fold any named part onto another" in msg


def test_every_phrasing_of_a_part_names_it():
    for g in GARMENT_KINDS:
        for part in keypoint_names(g):
            for phrase in language.PARTS[part]["seen"] + language.PARTS[part]["unseen"]:
                found = [c for c in grammar.chunks(grammar.words(f"the {phrase}")) if c.kind == "part"]
                assert len(found) == 1 and grammar.resolve(found[0].value, g) == [part], (g, phrase)


def test_lexicon_covers_the_language_module():
    said = {w for opts in grammar.GARMENTS.values() for w in opts}
    for kind, v in language.GARMENT_WORDS.items():
        for w in v["seen"] + v["unseen"]:
            assert grammar.garments_named(f"fold the {w}") == {kind}, w
    assert "tee" in said and "jeans" in said


def test_clauses_split_at_connectives_not_inside_parts():
    assert grammar.clauses("First fold the top and bottom edges in, then the right and the left side, "
                           "and after that fold it in half. Then tuck the corners in and fold it up") == [
        ["fold", "the", "top", "and", "bottom", "edges", "in"], ["the", "right", "and", "the", "left", "side"],
        ["fold", "it", "in", "half"], ["tuck", "the", "corners", "in"], ["fold", "it", "up"]]
    assert grammar.clauses("fold the towel in half, right over left") == [
        ["fold", "the", "towel", "in", "half", "right", "over", "left"]]


# --- whole folds: commands that name no part --------------------------------------------------------

DIAGONAL = [("top_left", "bottom_right")]
HALF = {"towel": [("top_left", "top_right")], "tshirt": [("bottom_middle", "collar")],
        "trousers": [("left_waist", "right_waist"), ("left_leg", "right_leg")]}


def task_steps(task: str) -> list[tuple[str, str]]:
    return [(s.pick, s.place) for s in TASKS[task].steps]


@pytest.mark.parametrize("command, want", [
    # one fold: "a triangle", "diagonally", "in half", "once"
    ("fold the rag into one triangle", DIAGONAL), ("Could you fold the hanky diagonally", DIAGONAL),
    ("fold the dishcloth in half along the diagonal", DIAGONAL), ("make the napkin a triangle", DIAGONAL),
    ("fold the washcloth into a triangle just once", DIAGONAL), ("fold the napkin in half", HALF["towel"]),
    ("fold the napkin once", HALF["towel"]), ("halve the rag one time", HALF["towel"]),
    ("fold the tee in half", HALF["tshirt"]), ("fold the joggers in half", HALF["trousers"]),
    ("fold the chinos just once", HALF["trousers"]),
    # two folds: "twice", "quarters", "a small triangle", "again"
    ("fold the hanky into a tiny triangle", task_steps("DTF")), ("fold the rag diagonally two times", task_steps("DTF")),
    ("fold the napkin into a triangle and then fold it once more", task_steps("DTF")),
    ("fold the dishcloth into fourths", task_steps("DSF")), ("fold the napkin in half, then again", task_steps("DSF")),
    ("fold the sweatpants in half twice", task_steps("TF")), ("fold the chinos into quarters", task_steps("TF")),
    ("fold the polo in half twice", [("bottom_middle", "collar"), ("left_sleeve", "right_sleeve")]),
    ("fold the napkin in half from right to left twice", [("top_right", "top_left"), ("bottom_left", "top_left")]),
    # a task by its name, or a phrasing only that task fits
    ("please do the shirt fold", task_steps("TSF")), ("the jeans fold please", task_steps("TF")),
    ("do a double triangle fold on the rag", task_steps("DTF")), ("fold the jersey", task_steps("TSF")),
    ("fold my sweatpants", task_steps("TF")), ("fold the polo in thirds", task_steps("TSF")),
    # directions said in other ways, and lengthwise / crosswise
    ("fold the hanky in half from the right", [("top_right", "top_left")]),
    ("fold the chinos in half from the right", [("right_waist", "left_waist"), ("right_leg", "left_leg")]),
    ("fold the joggers in half crossways", [("right_leg", "right_waist"), ("left_leg", "left_waist")]),
    ("fold the chinos lengthways", HALF["trousers"]),
    ("fold the hanky in half horizontally", [("bottom_left", "top_left")]),
    ("fold the jersey in half vertically", [("left_sleeve", "right_sleeve")]),
    # "fold it up" after parts is the garment's fold
    ("tuck the jersey's sleeves in and then fold it up", task_steps("TSF")),
])
def test_count_words_tasks_and_directions(command, want):
    assert steps(command) == want


@pytest.mark.parametrize("command, want", [
    # garment words: "flannel", "serviette", "leggings", "khakis", one "pant leg"; "the square", not "a square"
    ("halve the flannel twice", task_steps("DSF")), ("fold the serviette diagonally twice", task_steps("DTF")),
    ("fold my leggings", task_steps("TF")),
    ("put the left pant leg onto the right pant leg", [("left_leg", "right_leg")]),
    ("fold the square into quarters", task_steps("DSF")),
    # a list of parts with commas, a count after the sides, "the bottom of the legs"
    ("bring the bottom right, bottom left and top left corners into the middle",
     [("bottom_right", "centre"), ("bottom_left", "centre"), ("top_left", "centre")]),
    ("fold the bottom two corners of the rag up to the middle",
     [("bottom_right", "centre"), ("bottom_left", "centre")]),
    ("fold the bottom of the right leg up to the knee", [("right_leg", "right_knee")]),
    # the adverb between the verb and its part, a purpose after "so"
    ("tuck in both sleeves of the polo", [("right_sleeve", "centre"), ("left_sleeve", "centre")]),
    ("fold over the right sleeve onto the left sleeve", [("right_sleeve", "left_sleeve")]),
    ("lift up the bottom right corner and lay it on the top left corner", [("bottom_right", "top_left")]),
    ("fold the corners of the rag in so that they touch", task_steps("FCIF")),
    ("bring all four corners together so they meet at the centre", task_steps("FCIF")),
    # two folds joined by "and" without a second verb; one place said for both
    ("fold the top right corner to the bottom left corner and the top left corner to the bottom right one",
     [("top_right", "bottom_left"), ("top_left", "bottom_right")]),
    ("fold the left sleeve and then the right sleeve to the collar",
     [("left_sleeve", "collar"), ("right_sleeve", "collar")]),
    # "the same" with the twin: its place mirrored when it lies on the first part's side
    ("fold the right hem up to the right knee, then do the same with the left hem",
     [("right_leg", "right_knee"), ("left_leg", "left_knee")]),
    # a clause with no part: what was folded ("then up to the waist", "both"), or the garment ("it")
    ("fold the right leg over the left one and then up to the waistband",
     [("right_leg", "left_leg"), ("left_leg", "left_waist")]),
    ("lay the left leg on the right leg, then fold both up to the waist",
     [("left_leg", "right_leg"), ("right_leg", "right_waist")]),
    ("fold the slacks in half lengthwise and then fold them up to the waist",
     [("left_waist", "right_waist"), ("left_leg", "right_leg"), ("right_leg", "right_waist")]),
    ("fold it up to the collar", [("bottom_middle", "collar")]),
    # "leg over leg", "one leg onto the other": the trousers fold's first step
    ("fold the joggers leg over leg and then bring the hems up to the waist", task_steps("TF")),
    ("lay one leg over the other and then fold the jeans in half from the bottom", task_steps("TF")),
    # a second fold in half of trousers folds the stacked legs once; "again" on a later fold is that fold
    ("fold the khakis in half lengthways, then in half again",
     [("left_waist", "right_waist"), ("left_leg", "right_leg"), ("right_leg", "right_waist")]),
    ("fold the napkin in half from left to right, then in half again from bottom to top",
     [("top_left", "top_right"), ("bottom_right", "top_right")]),
    # a task by a shorter name; a size said as "times smaller" is not a count of folds
    ("do the corners in fold on the napkin", task_steps("FCIF")), ("fold the rag like an envelope", task_steps("FCIF")),
    ("make the rag four times smaller: fold it in half twice", task_steps("DSF")),
    # "the other two corners", "the remaining ones": the parts of that noun not folded yet
    ("fold the top right and bottom left corners to the centre, then fold the other two corners in",
     [("top_right", "centre"), ("bottom_left", "centre"), ("top_left", "centre"), ("bottom_right", "centre")]),
    ("fold the top left corner into the middle, then the rest of the corners",
     [("top_left", "centre"), ("top_right", "centre"), ("bottom_right", "centre"), ("bottom_left", "centre")]),
    ("fold the left corners of the rag into the middle, then the right ones",
     [("top_left", "centre"), ("bottom_left", "centre"), ("top_right", "centre"), ("bottom_right", "centre")]),
    # a sentence that only names the garment, beside steps that say how; "upwards"; "starting at"
    ("Please fold the polo. Sleeves in, then the bottom up to the collar.", task_steps("TSF")),
    ("fold the jersey upwards from the hem", [("bottom_middle", "collar")]),
    ("fold the napkin in half starting at the right", [("top_right", "top_left")]),
    ("fold the rag into a nice small square", task_steps("DSF")),
    # a word said before the command; a bare noun said once is a part, twice a shape; "ankles"; "right-hand"
    ("Okay, fold the polo in thirds", task_steps("TSF")),
    ("Right, fold the napkin into quarters", task_steps("DSF")),
    ("both sleeves to the middle, then hem to collar, on the polo", task_steps("TSF")),
    ("fold the napkin corner to corner, then corner to corner again", task_steps("DTF")),
    ("fold the ankles of the joggers up to the knees", [("left_leg", "left_knee"), ("right_leg", "right_knee")]),
    ("fold the bottom left-hand corner of the rag to the centre", [("bottom_left", "centre")]),
])
def test_more_ways_people_say_a_fold(command, want):
    assert steps(command) == want


def test_a_part_named_after_a_verb_and_prep_is_still_its_place():
    """The rule for a clause with no part ("then up to the waist") needs a clause without a verb: a
    misheard "fold on the lower" stays a refusal, not a fold of the garment's far side."""
    assert "does not say where" in refusal("fold on the lower edge of the towel")


def test_a_towel_folds_in_half_at_its_corners_where_they_fold_the_same():
    """A fold of one side (or edge) of the towel onto the other grasps the side's corner, as the
    double straight fold does, where the planner's picture shows the same fold as at the side's
    middle; on corners folded in to the centre it grasps the middle; a later fold grasps the corner
    beneath; an edge's middle folded elsewhere is grasped at a corner of that edge moved as far,
    where that folds the same."""
    assert steps("fold the rag in half from the bottom up") == [("bottom_left", "top_left")]
    assert steps("fold the four corners of the rag to the middle, then fold it in half from the left")[-1] == \
        ("left_middle", "right_middle")
    assert steps("fold the rag in half from the bottom, then in half from the right") == \
        [("bottom_left", "top_left"), ("top_right", "top_left")]
    assert steps("fold the left edge of the rag onto the right edge") == [("top_left", "top_right")]
    # an edge's middle folded elsewhere: a corner of that edge moved as far, where it folds the same
    assert steps("fold the top edge of the rag down to the centre") == [("top_left", "left_middle")]
    assert steps("fold the bottom edge of the rag to the top left corner") == [("bottom_middle", "top_left")]
    flat, a, b = layout.flat("towel"), ("top_left", "top_right"), ("left_middle", "right_middle")
    assert mpd(layout.fold(flat, *a).pos, layout.fold(flat, *b).pos) < SUCCESS_MPD_M
    assert layout.same_fold("towel", (), [a], [b]) and not layout.same_fold("towel", (), [a], [("top_left", "centre")])
    # the top left corner folded onto the left edge's middle lies on it: the middle is the part beneath
    folded = layout.after("towel", (("top_left", "left_middle"),))
    assert layout.parts_at(folded, "towel", keypoint_xy(flat, "left_middle"))[:2] == ["left_middle", "top_left"]


def test_the_other_parts_must_be_left_to_fold():
    assert "left to fold" in refusal("fold all the corners of the rag in, then the remaining corners")
    assert "left to fold" in refusal("fold the top left corner of the rag in, then the other two corners")


@pytest.mark.parametrize("command, notes", [
    ("fold the napkin in half", ["folding from left to right"]),
    ("fold the tee in half", ["folding from bottom to top"]),
    ("fold the joggers in half", ["folding from left to right"]),
    ("fold the hanky diagonally", ["folding the top left corner onto the bottom right corner"]),
    ("fold the chinos lengthways", ["folding lengthwise, from left to right"]),
    ("fold the polo in half twice", ["folding from bottom to top", "then folding from left to right"]),
    ("fold the dishcloth", ["folding it in half twice (the double straight fold)"]),
    ("fold both sleeves of the jersey", ["folding the right sleeve and the left sleeve in to the centre"]),
    ("fold the napkin in half from top to bottom", []), ("fold the jersey", []),
    ("Fold the Trousers in half from left to right", []),
])
def test_a_choice_left_open_is_made_and_said(command, notes):
    got = plan(command)
    assert got.notes == notes
    assert all(f"Note: {n}" in rule_based(build_prompt(command)) for n in notes)


@pytest.mark.parametrize("command, needles", [
    ("fold the dishcloth in thirds", ["thirds is not supported", "between named parts"]),
    ("fold the chinos into three", ["thirds is not supported"]),
    ("fold the tee diagonally", ["a T-shirt cannot be folded into a triangle"]),
    ("fold the rag into a paper plane", ["I do not know a fold that makes a paper"]),
    ("fold the napkin five times", ["at most twice"]),
    ("fold it in half", ["does not say which garment"]),
    ("do the double triangle fold on the shirt", ["the double triangle fold is a fold of a towel, not of a T-shirt"]),
    ("fold the left knee of the jeans onto the right knee twice", ["folded a second time would not move"]),
])
def test_refuses_only_what_cannot_be_folded_naming_why(command, needles):
    msg = refusal(command)
    for needle in needles:
        assert needle in msg, (needle, msg)

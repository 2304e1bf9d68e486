"""The prompt of the task planning module M_T (paper section III-B): what a language model is told.

A high-level command L_q and a short scene text become chat messages (OpenAI format): a system prompt
(role, primitives, the garment's named parts, the output format, the chain-of-thought instruction),
in-context examples drawn from the task library (tasks.TASKS with the *seen* command phrasings only;
the unseen ones are test data), then the scene and the command (in-context instruction learning,
ICIL, with chain-of-thought, CoT). The answer format it asks for ("Reasoning: ...", then a numbered
"Plan:" of sub-tasks, or "CANNOT: <why>") is written by `format_answer`; every backend answers in it,
the offline one (rules.py) included, and planner.parse_plan reads it back.

Stated choice: the in-context examples show the tasks' full plans, including the steps tasks.py flags
as unseen tasks (UT). Those flags are about the perception model's training data; the planner's
prompt is not training data, and a planner that never saw a plan could not be graded against it.
"""
from __future__ import annotations

from typing import Sequence

from t2f_lite.data import language
from t2f_lite.data.tasks import TASKS
from t2f_lite.planning.grammar import detect_garment
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names

Messages = list  # list[dict[str, str]]: {"role": "system" | "user" | "assistant", "content": str}

MAX_COMMAND_CHARS = 500
MAX_SUBTASKS = 12
REFUSAL_PREFIX = "CANNOT:"


# --------------------------------------------------------------------------------------------------
# the prompt (section III-B: ICIL + CoT)

ROLE = ("You are the task planner of a robot arm that folds garments lying flat on a table. You turn "
        "a person's high-level command into the sequence of atomic sub-tasks the robot executes one "
        "after the other.")

PRIMITIVES = ("The robot has three primitives, always used together as one pick-and-place sub-task: "
              "grasp (close the gripper on a named part of the garment), move-to-position (carry the "
              "grasped part while holding it) and place (release it on another named part). Every "
              "sub-task moves one part onto another; parts are tracked, so after a fold a part is "
              "wherever the fold has put it.")

OUTPUT_FORMAT = ("Answer in exactly this format:\n"
                 "Reasoning: <one short paragraph: which fold the command asks for, which parts must "
                 "move where, and in which order>\n"
                 "Note: <only where the command leaves a choice open, e.g. which way to fold in half: "
                 "the sensible choice you made, e.g. 'folding from left to right'; one line per choice>\n"
                 "Plan:\n"
                 "1. Grasp the <part> of the <garment> and place it to the <part>\n"
                 "2. ...\n"
                 "Use only the part names listed above, word for word, and nothing after the plan. "
                 f"If the command cannot be done by folding this garment with these primitives, "
                 f"answer with one line instead: {REFUSAL_PREFIX} <why>.")

COT = ("Think step by step: first reason about the final folded shape the command describes and the "
       "folds that produce it, then write one sub-task per fold. Count words decide how many folds: "
       "'a triangle', 'diagonally', 'in half' and 'once' mean one fold; 'twice', 'quarters', 'a small "
       "triangle' and 'again' mean two. Refuse only what cannot be folded, and say why.")

# why each task's plan is what it is: the reasoning of the in-context examples and of rule_based
REASONING = {
    "DSF": ("The command asks for a double straight fold: the towel is folded in half twice and ends "
            "as a rectangle a quarter of its size. First the top edge comes down onto the bottom edge "
            "(the top left corner onto the bottom left corner); then the right half folds onto the "
            "left half (the bottom right corner onto the bottom left corner)."),
    "DTF": ("The command asks for a double triangle fold: the towel is folded along a diagonal twice "
            "and ends as a triangle a quarter of its size. First the top left corner goes onto the "
            "opposite, bottom right corner; then the triangle is halved by bringing the bottom left "
            "corner onto the top right corner."),
    "FCIF": ("The command asks for a four corners inward fold: each corner of the towel is folded "
             "onto the centre, one after the other, so the towel ends as a square half its area. The "
             "order goes round the towel: top left, top right, bottom right, bottom left."),
    "TSF": ("The command asks for the T-shirt fold: the sleeves are folded in to the middle, right "
            "then left, and then the shirt is folded in half by bringing the bottom hem up to the "
            "collar."),
    "TF": ("The command asks for the trousers fold: one leg is laid onto the other (the left leg "
           "onto the right leg), and then the stacked legs are folded in half by bringing the hem of "
           "the right leg up to the right waist."),
}


def garment_parts(garment: str) -> list[str]:
    """The canonical phrases of a garment's named parts (language.PARTS for keypoint_names)."""
    return [language.canonical_part(p) for p in keypoint_names(garment)]


def describe_scene(garment: str | None) -> str:
    """The paper's textual scene description: the garment type and its visible parts."""
    if garment is None:
        return "A garment lies flat on the table."
    return (f"A {language.canonical_garment(garment)} lies flat and spread out on the table. "
            f"Visible parts: {', '.join(garment_parts(garment))}.")


def task_subtasks(task: str) -> list[str]:
    """The canonical sub-task instructions of a task's plan (tasks.TASKS)."""
    t = TASKS[task]
    return [language.instruction(s.pick, s.place, t.garment) for s in t.steps]


def format_answer(reasoning: str, subtasks: Sequence[str], notes: Sequence[str] = ()) -> str:
    """The output format the prompt asks for: 'Reasoning: ...', a 'Note: ...' line per choice the
    planner made where the command left one open, then a numbered 'Plan:' block."""
    lines = [f"Reasoning: {reasoning}", *(f"Note: {n}" for n in notes), "Plan:"]
    lines += [f"{i}. {s}" for i, s in enumerate(subtasks, 1)]
    return "\n".join(lines)


def _user_message(command: str, scene: str) -> str:
    return f"Scene: {scene}\nCommand: {command}"


def check_command(command: object) -> str:
    """The command with its whitespace collapsed; ValueError for an empty, non-text or too long one."""
    if not isinstance(command, str) or not command.strip():
        raise ValueError(f"a command must be a non-empty string, got {command!r}")
    if len(command) > MAX_COMMAND_CHARS:
        raise ValueError(f"a command has at most {MAX_COMMAND_CHARS} characters, got {len(command)}")
    return " ".join(command.split())


def build_prompt(command: str, scene: str | None = None) -> Messages:
    """Section III-B: the chat messages (OpenAI format) that ask a language model for a plan.

    [system: role, primitives, the garment's named parts, output format, CoT instruction],
    then one in-context example per task (user: scene + a seen command; assistant: reasoning + plan),
    then the user's scene + command. scene: a short text (garment type and visible parts); by default
    built from the garment the command names (describe_scene).
    """
    command = check_command(command)
    if scene is not None and (not isinstance(scene, str) or not scene.strip()):
        raise ValueError(f"scene must be a non-empty string or None, got {scene!r}")
    garment = detect_garment(command) or (detect_garment(scene) if scene else None)
    if scene is None:
        scene = describe_scene(garment)
    kinds = [garment] if garment else list(GARMENT_KINDS)
    parts = "\n".join(f"- the {language.canonical_garment(g)}: {', '.join(garment_parts(g))}"
                      for g in kinds)
    parts = ("Named parts you may use (the examples below also show other garments):\n" + parts
             if garment else "Named parts of each garment you may use:\n" + parts)
    system = "\n\n".join([ROLE, PRIMITIVES, parts, OUTPUT_FORMAT, COT])
    messages = [{"role": "system", "content": system}]
    for name, t in TASKS.items():  # ICIL: one worked example per task, seen phrasing only
        messages.append({"role": "user",
                         "content": _user_message(language.COMMANDS[name]["seen"][0],
                                                  describe_scene(t.garment))})
        messages.append({"role": "assistant",
                         "content": format_answer(REASONING[name], task_subtasks(name))})
    messages.append({"role": "user", "content": _user_message(command, scene)})
    return messages

"""The five folding tasks and the expert (oracle) that runs them (paper section IV, after Deng et al.).

A task is a garment and a sequence of sub-tasks. A sub-task names a pick keypoint, a place keypoint and
a gamma: the expert grasps the pick keypoint and places it at pick + gamma * (target - pick), where
target is the place keypoint's current position (keypoints are tracked particles, so they move with
the cloth). Each sub-task's instruction has the paper's form (language.py):
"Grasp the <pick part> of the <garment> and place it to the <place part>".

Unseen tasks (UT): a sub-task flagged `unseen` is a pick/place combination that appears nowhere in
training, in any wording (as in the benchmark of Deng et al. that the paper follows: "the bottom-right
corner in the corner fold; the left sleeve when the right one is seen"). Training demonstrations come
from the plans' other steps (those after an unseen step too: training_plans) and from the mirror
`variants` below, which never contain a flagged combination (a test checks it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from t2f_lite.sim.cloth import Cloth, action_mode, copy_cloth, is_covered, keypoint_xy, make_garment, pick_place
from t2f_lite.sim.garments import check_kind, keypoint_names

MAX_OPEN_STEPS = 4          # an open plan has 1 .. MAX_OPEN_STEPS sub-tasks
OPEN_TRIES = 24             # candidate pick/place pairs tried for each step before the plan ends


@dataclass(frozen=True)
class SubTask:
    """One pick-and-place step: pick keypoint, place keypoint, gamma, and the unseen-task flag."""

    pick: str
    place: str
    gamma: float = 1.0
    unseen: bool = False


@dataclass(frozen=True)
class Task:
    """A folding task: its garment, its plan (the evaluated steps) and the training-only variants."""

    name: str
    garment: str
    title: str
    steps: tuple
    variants: tuple = ()


def _s(pick: str, place: str, gamma: float = 1.0, unseen: bool = False) -> SubTask:
    return SubTask(pick, place, gamma, unseen)


TASKS: dict[str, Task] = {
    "DSF": Task("DSF", "towel", "double straight fold", (
        _s("top_left", "bottom_left"), _s("bottom_right", "bottom_left", unseen=True)), variants=(
        (_s("top_right", "bottom_right"), _s("bottom_left", "bottom_right")),
        (_s("top_left", "top_right"), _s("bottom_right", "top_right")),
        (_s("bottom_left", "top_left"), _s("top_right", "top_left")))),
    "DTF": Task("DTF", "towel", "double triangle fold", (
        _s("top_left", "bottom_right"), _s("bottom_left", "top_right", unseen=True)), variants=(
        (_s("top_right", "bottom_left"), _s("bottom_right", "top_left")),
        (_s("bottom_right", "top_left"), _s("top_right", "bottom_left")))),
    "FCIF": Task("FCIF", "towel", "four corners inward fold", (
        _s("top_left", "centre"), _s("top_right", "centre"), _s("bottom_right", "centre", unseen=True),
        _s("bottom_left", "centre")), variants=(
        (_s("bottom_left", "centre"), _s("top_left", "centre"), _s("top_right", "centre")),)),
    "TSF": Task("TSF", "tshirt", "T-shirt fold", (
        _s("right_sleeve", "centre"), _s("left_sleeve", "centre", unseen=True),
        _s("bottom_middle", "collar")), variants=(
        (_s("right_sleeve", "centre"), _s("bottom_middle", "collar")),
        (_s("bottom_middle", "collar"),))),
    "TF": Task("TF", "trousers", "trousers fold", (
        _s("left_leg", "right_leg"), _s("right_leg", "right_waist", unseen=True)), variants=(
        (_s("right_leg", "left_leg"), _s("left_leg", "left_waist")),)),
}

TASK_NAMES = tuple(TASKS)


def check_task(name: str) -> Task:
    """The task called `name`; unknown names raise a ValueError listing the five tasks."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")
    return TASKS[name]


def unseen_combinations() -> set[tuple[str, str, str]]:
    """(garment, pick, place) of every sub-task flagged as an unseen task."""
    return {(t.garment, s.pick, s.place) for t in TASKS.values() for s in t.steps if s.unseen}


def training_plans(task: str) -> list[tuple]:
    """The step sequences training data may come from: the whole plan and every variant. The expert
    runs each to its end; dataset.py stores every step except the unseen ones, so a step after an
    unseen one (TSF's third, FCIF's fourth) is stored from the state the expert's unseen step made
    (an arguable choice, stated in the README's "Data splits": its image shows the unseen step's
    result, never its action or instruction)."""
    t = check_task(task)
    return [t.steps, *t.variants]


def oracle_action(cloth: Cloth, sub: SubTask) -> tuple[np.ndarray, np.ndarray]:
    """The expert's action: (pick xy, place xy) in world metres for a sub-task on this cloth."""
    pick = keypoint_xy(cloth, sub.pick)
    target = keypoint_xy(cloth, sub.place)
    return pick, pick + sub.gamma * (target - pick)


def run_oracle(task: str | Task, cloth: Cloth | None = None, seed: int = 0,
               steps: tuple | None = None) -> list[Cloth]:
    """Run a task's plan (or given steps) with the expert from `cloth` (default: a new garment).

    Returns the states [s_0, s_1, ..., s_n]: the initial state and the state after every step.
    The input cloth is not modified.
    """
    t = check_task(task) if isinstance(task, str) else task
    if cloth is None:
        cloth = make_garment(t.garment, seed)
    if cloth.kind != t.garment:
        raise ValueError(f"task {t.name} folds a {t.garment}, got a {cloth.kind}")
    state = copy_cloth(cloth)
    states = [copy_cloth(state)]
    for sub in (t.steps if steps is None else steps):
        pick, place = oracle_action(state, sub)
        pick_place(state, pick, place)
        states.append(copy_cloth(state))
    return states


def open_plan(garment: str, seed: int, rng: np.random.Generator,
              max_steps: int = MAX_OPEN_STEPS) -> tuple[SubTask, ...]:
    """An open plan: 1 .. max_steps sub-tasks over the garment's named parts that no task need hold,
    the kind of plan the planner writes for an open command ("fold the left sleeve in, then ...").

    Each step is a random pair of two different named parts (keypoint_names) that is valid on the
    state the earlier steps left: the part to grasp is in sight (no fold covers it: a gripper cannot
    grasp what the camera cannot see; cloth.is_covered) and the expert's pull folds (pick_place's mode
    "fold"; one the simulator turns into a drag is redrawn). Up to OPEN_TRIES pairs are drawn per
    step; the plan ends early if none is valid. The garment starts from make_garment(garment, seed);
    the plan is deterministic in (garment, seed, rng's state).
    """
    check_kind(garment)
    names = keypoint_names(garment)
    cloth = make_garment(garment, seed)
    steps: list[SubTask] = []
    for _ in range(int(rng.integers(1, max_steps + 1))):
        for _ in range(OPEN_TRIES):
            i, j = rng.choice(len(names), size=2, replace=False)
            sub = SubTask(names[i], names[j])
            if is_covered(cloth, cloth.keypoints[sub.pick]):
                continue
            action = oracle_action(cloth, sub)
            if action_mode(cloth, *action) == "fold":
                pick_place(cloth, *action)
                steps.append(sub)
                break
        else:
            break
    if not steps:
        raise RuntimeError(f"no valid pair of named parts of the {garment} (seed {seed}): none in sight folds")
    return tuple(steps)


def task_points(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Every pick and place point (S, 3) of the five tasks' plans run by the expert from garment
    seed `seed` (world metres; z is the grasped particle's height or 0 for the place). Used to check
    that the UR5 reaches every sub-task (bench robot)."""
    picks, places = [], []
    for t in TASKS.values():
        state = make_garment(t.garment, seed)
        for sub in t.steps:
            pick, place = oracle_action(state, sub)
            h = float(state.height[state.keypoints[sub.pick]])
            picks.append([pick[0], pick[1], h])
            places.append([place[0], place[1], 0.0])
            pick_place(state, pick, place)
    return np.array(picks), np.array(places)

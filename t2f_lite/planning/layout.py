"""Where the named parts lie as a plan folds the garment: the offline planner's picture of the state
(paper section III-B: the planner reasons over the garment's parts, step after step).

A person who says "fold the left leg onto the right leg, then fold the legs up to the waist" means
one second fold: the legs lie on each other, and grasping the one beneath lifts both (the trousers
fold's second step, "the right leg to the right waist"). The rules see that by running the
simulator's own fold on a picture of the garment: the flat garment of its middle size
(garments.SIZE_BOUNDS) at the table centre, unrotated, folded step by step by the expert's
pick-and-place (tasks.oracle_action, cloth.pick_place), which folds the cloth on the pick's side of
the fold line that is joined to the grasp (a leg folded up to its knee takes that leg's hem, not the
other leg's). Parts closer than STACK_M lie on each other; the part lower on the table
(cloth.height) is the one beneath. Two ways of folding are the same fold when their pictures end
within the benchmark's success threshold (metrics.mpd < SUCCESS_MPD_M: `same_fold`). A state is a
Cloth; each fold costs the simulator about 0.07 s, so the planner asks only for a fold that names
several parts, a towel's fold in half, or a step at an edge's middle (`after` caches by the steps
so far).
"""
from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np

from t2f_lite.data.tasks import SubTask, oracle_action
from t2f_lite.sim.cloth import Cloth, copy_cloth, keypoint_xy, make_garment, pick_place
from t2f_lite.sim.garments import SIZE_BOUNDS, keypoint_names
from t2f_lite.sim.metrics import SUCCESS_MPD_M, mpd

STACK_M = 0.03  # parts this close (metres) lie on each other


@lru_cache(maxsize=None)
def _flat(garment: str) -> Cloth:
    size = {k: (lo + hi) / 2 for k, (lo, hi) in SIZE_BOUNDS[garment].items()}
    return make_garment(garment, 0, angle_deg=0.0, shift=(0.0, 0.0), size=size)


def flat(garment: str) -> Cloth:
    """The flat garment the planner pictures (a new Cloth: middle size, centred, unrotated)."""
    return copy_cloth(_flat(garment))


def fold(state: Cloth, pick: str, place: str) -> Cloth:
    """The state after the expert's fold of `pick` onto `place` (a new Cloth; `state` is kept)."""
    out = copy_cloth(state)
    pick_place(out, *oracle_action(out, SubTask(pick, place)))
    return out


@lru_cache(maxsize=512)
def after(garment: str, steps: tuple[tuple[str, str], ...]) -> Cloth:
    """The pictured garment after the (pick, place) steps, each folded in turn (cached: a spoken
    command's candidate transcripts share their plans' beginnings). Read it; do not change it."""
    if not steps:
        return _flat(garment)
    return fold(after(garment, steps[:-1]), *steps[-1])


def lies_on(state: Cloth, part: str, place: str) -> bool:
    """Whether `part` lies on `place` (within STACK_M): a fold of it there would move nothing."""
    return bool(np.linalg.norm(keypoint_xy(state, part) - keypoint_xy(state, place)) < STACK_M)


def stacks(state: Cloth, parts: list[str]) -> list[list[str]]:
    """`parts` grouped into stacks (parts within STACK_M of the first of their stack), in the order
    first said; within a stack the part beneath (lowest on the table) first."""
    groups: list[list[str]] = []
    for p in parts:
        for g in groups:
            if lies_on(state, p, g[0]):
                g.append(p)
                break
        else:
            groups.append([p])
    return [_beneath_first(state, g) for g in groups]


def _beneath_first(state: Cloth, parts: list[str]) -> list[str]:
    return sorted(parts, key=lambda p: (float(state.height[state.keypoints[p]]), parts.index(p)))


def parts_at(state: Cloth, garment: str, xy: np.ndarray) -> list[str]:
    """The garment's parts lying within STACK_M of the point xy (metres), the part beneath first."""
    return _beneath_first(state, [k for k in keypoint_names(garment)
                                  if np.linalg.norm(keypoint_xy(state, k) - xy) < STACK_M])


def same_fold(garment: str, done: tuple, a: Sequence[tuple[str, str]], b: Sequence[tuple[str, str]]) -> bool:
    """Whether the steps `a` and the steps `b`, each after the steps `done`, leave the picture within
    the benchmark's success threshold of each other (mean particle distance, metrics.mpd)."""
    return mpd(after(garment, done + tuple(a)).pos, after(garment, done + tuple(b)).pos) < SUCCESS_MPD_M

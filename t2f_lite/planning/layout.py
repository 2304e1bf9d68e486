"""Where the named parts lie as a plan folds the garment: the offline planner's picture of the state
(paper section III-B: the planner reasons over the garment's parts, step after step).

A person who says "fold the left leg onto the right leg, then fold the legs up to the waist" means
one second fold: the legs lie on each other, and grasping the one beneath lifts both (the trousers
fold's second step, "the right leg to the right waist"). The rules see that with a paper model of
the cloth: every named part starts where the flat garment has it (garments.keypoint_layout), and a
fold of `pick` onto `place` reflects every part on the pick's side of their perpendicular bisector
one layer up (metrics.fold_target's ideal fold; the simulator's pick_place folds about the same
line). Parts closer than STACK_M are one stack; the part with the fewest layers above the table is
the one beneath.
"""
from __future__ import annotations

import numpy as np

from t2f_lite.sim.garments import keypoint_layout
from t2f_lite.sim.metrics import fold_line, reflect

STACK_M = 0.03  # parts this close (metres, in the paper model) lie on each other


def flat(garment: str) -> dict:
    """The flat garment: {"xy": {part: (2,) array}, "layer": {part: 0}}."""
    xy = {p: np.array(v, dtype=np.float64) for p, v in keypoint_layout(garment).items()}
    return {"xy": xy, "layer": dict.fromkeys(xy, 0)}


def fold(state: dict, pick: str, place: str) -> dict:
    """The state after the ideal fold of `pick` onto `place` (a new dict): the parts on the pick's side
    of their bisector reflected across it, one layer up. A pick already on its place moves nothing."""
    xy, layer = dict(state["xy"]), dict(state["layer"])
    p, q = xy[pick], xy[place]
    if np.linalg.norm(p - q) < STACK_M:
        return {"xy": xy, "layer": layer}
    c, d = fold_line(p, q)
    normal = np.array([d[1], -d[0]])
    side = np.sign((p - c) @ normal)
    for name, v in state["xy"].items():
        if (v - c) @ normal * side > 0:
            xy[name] = reflect(v[None], c, d)[0]
            layer[name] += 1
    return {"xy": xy, "layer": layer}


def stacks(state: dict, parts: list[str]) -> list[list[str]]:
    """`parts` grouped into stacks (parts within STACK_M of one another), in the order first said;
    within a stack the part beneath (fewest layers) first."""
    groups: list[list[str]] = []
    for p in parts:
        for g in groups:
            if np.linalg.norm(state["xy"][p] - state["xy"][g[0]]) < STACK_M:
                g.append(p)
                break
        else:
            groups.append([p])
    return [sorted(g, key=lambda p: (state["layer"][p], g.index(p))) for g in groups]

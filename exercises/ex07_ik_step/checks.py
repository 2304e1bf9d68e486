"""Checks of exercise 7 (one DLS IK step, paper section III-D), 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's own
t2f_lite.robot.ur5.dls_step) on seeded UR5 configurations and targets and records what it returns;
the grader compares the two records (t2f_lite/grading.py). The clamp and the convergence checks test properties
of the student's own steps (the clamp against the student's unclamped step, convergence as an error
below a tolerance), so a wrong damping costs only the checks about the damping.
"""
from __future__ import annotations

import math
import types

import torch

from t2f_lite.grading import Check, Recorder
from t2f_lite.robot import ur5

REFERENCE = types.SimpleNamespace(dls_step=ur5.dls_step)


def _case(seed: int, spread: float, n: int = 16):
    g = torch.Generator().manual_seed(seed)
    q_goal = (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    q = q_goal + spread * (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1)
    return q, ur5.fk(q_goal)


def _call(m, q, target, **kw):
    q_next = m.dls_step(q.clone(), target.clone(), **kw)
    assert isinstance(q_next, torch.Tensor) and q_next.shape == q.shape, \
        f"dls_step must return a tensor of shape {tuple(q.shape)}, got {getattr(q_next, 'shape', type(q_next))}"
    return q_next.detach().to(torch.float64)


STEP_HINT = ("the property that failed: one damped-least-squares step from the reference's q and "
             "target; look at the error e (position first, then the rotation's log, in the base "
             "frame), the Jacobian's rows and where lambda enters (notebook 08, 'Inverse kinematics')")
CONVERGE_STEPS, CONVERGE_POS_M, CONVERGE_ROT_RAD = 30, 1e-4, 1e-4   # 0.1 mm, 0.006 deg


def check_small_step(m, out: Recorder) -> None:
    for seed in range(3):
        q, target = _case(seed, 0.05)
        out.close(_call(m, q, target), atol=1e-8, what="q after one step", hint=STEP_HINT)


def check_damping(m, out: Recorder) -> None:
    q, target = _case(3, 0.2)
    for lam in (0.01, 0.3):
        out.close(_call(m, q, target, damping=lam), atol=1e-8, what=f"q after one step with damping {lam}",
                  hint="the property that failed: how strongly lambda damps the step; look at the "
                       "regularised matrix of the DLS step (it is lambda squared that is added)")


def check_step_clamp(m, out: Recorder) -> None:
    """Properties of the student's own steps, whatever its damping: no joint moves more than
    max_step, and the clamped step is the student's unclamped step clipped to +-max_step."""
    q, target = _case(4, 1.5)
    free = _call(m, q, target, max_step=1e6) - q          # far inside the joint limits: no limit clamps
    got = _call(m, q, target, max_step=0.1) - q
    out.below(float(got.abs().max()), 0.1 + 1e-9, what="the largest joint step (rad) with max_step = 0.1",
              hint="the property that failed: each joint's step is clamped to +-max_step before it is added")
    out.close(got - free.clamp(-0.1, 0.1), atol=1e-8,
              what="your step with max_step = 0.1 minus your own unclamped step clipped to +-0.1 (it should be 0)",
              hint="the property that failed: the clamp acts per joint on the step dq, not on q, and "
                   "does not rescale the other joints")


def check_converges(m, out: Recorder) -> None:
    """A property, not the reference's iterates: from 16 starts 0.3 rad off well-conditioned goals
    (smallest singular value of J above 0.1), the pose error falls below a tolerance."""
    g = torch.Generator().manual_seed(5)
    q_goal = (torch.rand(64, 6, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    q_goal = q_goal[torch.linalg.svdvals(ur5.jacobian(q_goal))[:, -1] > 0.1][:16]
    q = q_goal + 0.3 * (torch.rand(len(q_goal), 6, generator=g, dtype=torch.float64) * 2 - 1)
    target = ur5.fk(q_goal)
    for _ in range(CONVERGE_STEPS):
        q = _call(m, q, target)
    e = ur5.pose_error(ur5.fk(q), target)
    hint = ("the property that failed: repeated steps must drive the pose error to zero; look at the sign "
            "of e (target minus current) and at the rotation error's frame")
    out.below(float(e[:, :3].norm(dim=1).max()), CONVERGE_POS_M, hint=hint,
              what=f"the largest position error (m) over 16 targets after {CONVERGE_STEPS} steps "
                   "(default damping)")
    out.below(float(e[:, 3:].norm(dim=1).max()), CONVERGE_ROT_RAD, hint=hint,
              what=f"the largest rotation error (rad) over 16 targets after {CONVERGE_STEPS} steps "
                   "(default damping)")


CHECKS = [
    Check("one step near the goal", 3.0, check_small_step),
    Check("damping lambda enters as lambda^2 I", 3.0, check_damping),
    Check("per-joint step clamp", 2.0, check_step_clamp),
    Check("iterating converges", 2.0, check_converges),
]

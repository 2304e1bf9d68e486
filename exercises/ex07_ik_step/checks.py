"""Checks of exercise 7 (one DLS IK step, paper section III-D), 10 points; reference t2f_lite.robot."""
from __future__ import annotations

import math
import types

import torch

from t2f_lite import robot
from t2f_lite.grading import Check, assert_close


def _case(seed: int, spread: float, n: int = 16):
    g = torch.Generator().manual_seed(seed)
    q_goal = (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    q = q_goal + spread * (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1)
    return q, robot.fk(q_goal)


def _call(m, q, target, **kw):
    out = m.dls_step(q.clone(), target.clone(), **kw)
    assert isinstance(out, torch.Tensor) and out.shape == q.shape, \
        f"dls_step must return a tensor of shape {tuple(q.shape)}, got {getattr(out, 'shape', type(out))}"
    return out.detach().to(torch.float64)


def check_small_step(m: types.ModuleType) -> None:
    for seed in range(3):
        q, target = _case(seed, 0.05)
        assert_close(_call(m, q, target), robot.dls_step(q, target), atol=1e-8, what="q after one step")


def check_damping(m: types.ModuleType) -> None:
    q, target = _case(3, 0.2)
    for lam in (0.01, 0.3):
        assert_close(_call(m, q, target, damping=lam), robot.dls_step(q, target, damping=lam), atol=1e-8,
                     what=f"q after one step with damping {lam}")


def check_step_clamp(m: types.ModuleType) -> None:
    q, target = _case(4, 1.5)
    got = _call(m, q, target, max_step=0.1)
    assert (got - q).abs().max() <= 0.1 + 1e-9, "no joint may move more than max_step"
    assert_close(got, robot.dls_step(q, target, max_step=0.1), atol=1e-8, what="clamped step")


def check_converges(m: types.ModuleType) -> None:
    q, target = _case(5, 0.3)
    q_ref = q.clone()
    for _ in range(20):
        q = _call(m, q, target)
        q_ref = robot.dls_step(q_ref, target)
    e = robot.pose_error(robot.fk(q), target)[:, :3].norm(dim=1)
    e_ref = robot.pose_error(robot.fk(q_ref), target)[:, :3].norm(dim=1)
    assert (e <= e_ref + 1e-7).all(), \
        f"after 20 steps the position error is {float(e.max()):.2e} m; the reference reaches {float(e_ref.max()):.2e} m"
    assert_close(q, q_ref, atol=1e-6, what="q after 20 steps")


CHECKS = [
    Check("one step near the goal", 3.0, check_small_step),
    Check("damping lambda enters as lambda^2 I", 3.0, check_damping),
    Check("per-joint step clamp", 2.0, check_step_clamp),
    Check("iterating converges", 2.0, check_converges),
]

"""Checks of exercise 3 (the DoRA layer, paper section III-C; DoRA eqs. 2, 5, section 4.3), 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's own
t2f_lite.perception.peft) on seeded random float64 inputs and records what it returns; the grader
compares the two records (t2f_lite/grading.py). Every call gets copies of the inputs.
"""
from __future__ import annotations

import types

import numpy as np
import torch
import torch.nn.functional as F

from t2f_lite.grading import Check, Recorder
from t2f_lite.perception import peft

REFERENCE = types.SimpleNamespace(init_magnitude=peft.dora_init_magnitude, dora_forward=peft.dora_forward,
                                  dora_merge=peft.dora_merged_weight)

# (in, out, r) of the seeded cases: non-square on purpose, so a row norm and a column norm differ
SHAPES = [(7, 5, 2), (12, 16, 4), (9, 3, 1)]


NORM_HINT = ("the property that failed: one norm per output feature, i.e. per row of the (out x in) "
             "torch weight (the paper's 'column norm' of its (in x out) W); look at the dim of the norm")
FORWARD_HINT = ("the property that failed: DoRA eq. 5 computed without building W' (your inputs are the "
                "reference's; bias and leading dimensions vary); look at notebook 04, section 2")
GRAD_HINT = ("the property that failed: DoRA section 4.3 treats ||V|| as a constant in backward; the "
             "forward value is unchanged (notebook 04, section 5)")
MERGE_HINT = "the property that failed: W' of DoRA eq. 5 for the given m, A, B (notebook 04, section 6)"


def _case(seed: int, n_in: int, n_out: int, r: int, init: bool = False, bias: bool = True):
    g = torch.Generator().manual_seed(seed)
    kw = dict(generator=g, dtype=torch.float64)
    W = torch.randn(n_out, n_in, **kw) / n_in ** 0.5
    b = torch.randn(n_out, **kw) if bias else None
    A = torch.randn(r, n_in, **kw) / n_in ** 0.5
    if init:
        B, m = torch.zeros(n_out, r, dtype=torch.float64), torch.linalg.vector_norm(W, dim=1)
    else:
        B = 0.5 * torch.randn(n_out, r, **kw)
        m = torch.linalg.vector_norm(W, dim=1) * (1 + 0.3 * torch.randn(n_out, **kw))
    s = [2.0, 0.5, 2.5][seed % 3]
    return W, b, A, B, m, s


def _copies(*ts):
    return tuple(None if t is None else t.clone() for t in ts)


def _value(value, what: str) -> np.ndarray:
    if value is None:
        raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
    if not isinstance(value, torch.Tensor):
        raise AssertionError(f"{what} should be a torch.Tensor, got {type(value).__name__}")
    return value.detach().cpu().double().numpy()


def magnitude_is_row_norm(s, out: Recorder) -> None:
    for seed, (n_in, n_out, r) in enumerate(SHAPES):
        W = _case(seed, n_in, n_out, r)[0]
        out.close(_value(s.init_magnitude(W.clone()), "init_magnitude(W)"), atol=1e-10,
                  what=f"init_magnitude of a ({n_out} x {n_in}) weight (one norm per output feature)",
                  hint=NORM_HINT)


def equals_base_at_init(s, out: Recorder) -> None:
    for seed, (n_in, n_out, r) in enumerate(SHAPES):
        W, b, A, B, m, sc = _case(seed, n_in, n_out, r, init=True)
        x = torch.randn(4, n_in, generator=torch.Generator().manual_seed(100 + seed), dtype=torch.float64)
        y = _value(s.dora_forward(*_copies(x, W, b, A, B, m), sc), "dora_forward")
        out.close(y - F.linear(x, W, b).numpy(), atol=1e-9,
                  what="dora_forward(x) - (W x + b) with B = 0 and m = ||W|| (it should be 0)",
                  hint="the property that failed: at initialisation DoRA is the base layer; look at how "
                       "m / ||V|| and the bias enter")


def forward_matches_reference(s, out: Recorder) -> None:
    for seed, (n_in, n_out, r) in enumerate(SHAPES):
        for bias, lead in [(True, (6,)), (False, (2, 3))]:        # (N, in) and (B, T, in) inputs
            W, b, A, B, m, sc = _case(seed, n_in, n_out, r, bias=bias)
            x = torch.randn(*lead, n_in, generator=torch.Generator().manual_seed(200 + seed),
                            dtype=torch.float64)
            got = s.dora_forward(*_copies(x, W, b, A, B, m), sc)
            out.close(_value(got, "dora_forward"), atol=1e-9, rtol=1e-7,
                      what=f"dora_forward for x {tuple(x.shape)}, r={r}, scaling={sc}, "
                           f"bias {'given' if bias else 'None'}", hint=FORWARD_HINT)


def gradients_with_norm_detached(s, out: Recorder) -> None:
    for seed, (n_in, n_out, r) in enumerate(SHAPES):
        W, b, A, B, m, sc = _case(seed, n_in, n_out, r)
        gen = torch.Generator().manual_seed(300 + seed)
        x = torch.randn(5, n_in, generator=gen, dtype=torch.float64)
        g_out = torch.randn(5, n_out, generator=gen, dtype=torch.float64)
        leaves = [t.clone().requires_grad_(True) for t in (A, B, m)]
        y = s.dora_forward(x.clone(), W.clone(), b.clone(), *leaves, sc)
        if not isinstance(y, torch.Tensor) or not y.requires_grad:
            raise AssertionError("dora_forward's output does not depend on lora_A, lora_B, "
                                 "magnitude through autograd (no gradient can reach them)")
        (y * g_out).sum().backward()
        for name, t in zip(("lora_A", "lora_B", "magnitude"), leaves):
            if t.grad is None:
                raise AssertionError(f"no gradient reached {name}")
            out.close(t.grad.numpy(), atol=1e-9, rtol=1e-7,
                      what=f"the gradient of {name} (is ||V|| detached, DoRA section 4.3?)", hint=GRAD_HINT)


def merge_matches_reference(s, out: Recorder) -> None:
    for seed, (n_in, n_out, r) in enumerate(SHAPES):
        W, _, A, B, m, sc = _case(seed, n_in, n_out, r)
        got = s.dora_merge(*_copies(W, A, B, m), sc)
        out.close(_value(got, "dora_merge"), atol=1e-10, rtol=1e-8,
                  what=f"dora_merge for a ({n_out} x {n_in}) weight, r={r}, scaling={sc}", hint=MERGE_HINT)


def merged_equals_unmerged(s, out: Recorder) -> None:
    for seed, (n_in, n_out, r) in enumerate(SHAPES):
        W, b, A, B, m, sc = _case(seed, n_in, n_out, r)
        x = torch.randn(6, n_in, generator=torch.Generator().manual_seed(400 + seed), dtype=torch.float64)
        merged = s.dora_merge(*_copies(W, A, B, m), sc)
        _value(merged, "dora_merge")
        y = _value(s.dora_forward(*_copies(x, W, b, A, B, m), sc), "dora_forward")
        out.close(F.linear(x, merged.detach().double(), b).numpy() - y, atol=1e-9, rtol=1e-7,
                  what="F.linear(x, dora_merge(...), b) - dora_forward(x): merged minus unmerged (it should be 0)",
                  hint="the property that failed: your merge and your forward must be the same layer")


CHECKS = [
    Check("init_magnitude is one norm per output feature", 1.0, magnitude_is_row_norm),
    Check("dora_forward equals the base layer at initialisation", 1.0, equals_base_at_init),
    Check("dora_forward matches the reference", 3.0, forward_matches_reference),
    Check("gradients with ||V|| detached (section 4.3)", 2.0, gradients_with_norm_detached),
    Check("dora_merge matches the reference", 2.0, merge_matches_reference),
    Check("merged equals unmerged", 1.0, merged_equals_unmerged),
]

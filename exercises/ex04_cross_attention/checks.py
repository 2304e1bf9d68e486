"""Checks of exercise 4 (bidirectional cross-attention, paper section III-C, eqs. 3-8), 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's own
t2f_lite.perception.fusion) on seeded random float64 inputs and records what it returns; the grader
compares the two records (t2f_lite/grading.py). Every call gets copies of the inputs. The checks of
eqs. 3-8 lend the student's file the reference's attention, so a wrong attention costs only its own
checks.
"""
from __future__ import annotations

import types

import numpy as np
import torch

from t2f_lite.grading import Check, Recorder
from t2f_lite.perception import fusion

REFERENCE = types.SimpleNamespace(attention=fusion.attention,
                                  cross_attention_branch=fusion.bidirectional_cross_attention)

D, DH = 8, 4


def _weights(seed: int) -> dict:
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g, dtype=torch.float64) / 2  # noqa: E731
    w = {k: r(DH, D) for k in ("o_q", "o_k", "o_v", "l_q", "l_k", "l_v")}
    w.update(p=r(D, 2 * DH), p_bias=r(D), ln_w=1 + r(D), ln_b=r(D))
    return w


def _tokens(seed: int, b: int = 2, p: int = 6, t: int = 5, padded: bool = True):
    g = torch.Generator().manual_seed(100 + seed)
    f_o = torch.randn(b, p, D, generator=g, dtype=torch.float64)
    f_l = torch.randn(b, t, D, generator=g, dtype=torch.float64)
    mask = torch.ones(b, t, dtype=torch.bool)
    if padded:
        mask[0, 3:] = False
        mask[1, 1:3] = False
    return f_o, f_l, mask


def _value(value, what: str) -> np.ndarray:
    if value is None:
        raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
    if not isinstance(value, torch.Tensor):
        raise AssertionError(f"{what} should be a torch.Tensor, got {type(value).__name__}")
    return value.detach().double().numpy()


def _pair(value, what: str):
    if not isinstance(value, tuple) or len(value) != 2:
        raise AssertionError(f"{what} should return a tuple (out, weights)")
    return _value(value[0], what + " output"), _value(value[1], what + " weights")


def attention_plain(s, out: Recorder) -> None:
    for seed in range(3):
        g = torch.Generator().manual_seed(seed)
        q, k, v = (torch.randn(2, 3 + seed, 4, generator=g, dtype=torch.float64) for _ in range(3))
        got = _pair(s.attention(q.clone(), k.clone(), v.clone()), "attention")
        out.close(got[1], atol=1e-9, what="attention weights softmax(QK^T/sqrt d)",
                  hint="the property that failed: each row of weights is a softmax over the keys of "
                       "scaled dot products; look at the scale and the softmax's dim (eq. 4)")
        out.close(got[0], atol=1e-9, what="attention output (weights @ V)",
                  hint="the property that failed: the output is the weighted sum of the values")


def attention_masked(s, out: Recorder) -> None:
    g = torch.Generator().manual_seed(7)
    q, k, v = (torch.randn(2, 3, 4, generator=g, dtype=torch.float64) for _ in range(3))
    mask = torch.tensor([[True, False, True], [False, False, True]])
    got = _pair(s.attention(q.clone(), k.clone(), v.clone(), mask.clone()), "attention")
    out.close(got[1], atol=1e-9, what="masked attention weights (a masked key must get weight 0)",
              hint="the property that failed: a key whose mask is False gets weight exactly 0 and the "
                   "others still sum to 1; look at what you do before the softmax")
    out.close(got[0], atol=1e-9, what="masked attention output",
              hint="the property that failed: the output of masked attention uses the masked weights")


def branch_shape(s, out: Recorder) -> None:
    f_o, f_l, m = _tokens(0)
    f_hat = _value(s.cross_attention_branch(f_o.clone(), f_l.clone(), m.clone(), _weights(0)),
                   "cross_attention_branch")
    out.equal(list(f_hat.shape), what="the shape of F_hat",
              hint=f"F_hat should have the shape of F_o {tuple(f_o.shape)} (B, P+1, D), got {f_hat.shape}")


def _branch_matches(s, out: Recorder, padded: bool, what: str, hint: str) -> None:
    for seed in range(3):
        f_o, f_l, m = _tokens(seed, padded=padded)
        w = _weights(seed)
        got = _value(s.cross_attention_branch(f_o.clone(), f_l.clone(), m.clone(),
                                              {k: t.clone() for k, t in w.items()}),
                     "cross_attention_branch")
        out.close(got, atol=1e-8, what=what, hint=hint)


def branch_unpadded(s, out: Recorder) -> None:
    _branch_matches(s, out, False, "F_hat with every language token valid (eqs. 3-8, S_text pooled)",
                    "the property that failed: eqs. 3-8 with the reference's attention lent to your file; "
                    "look at which tokens give the queries and which the keys in each direction, the "
                    "pooling, the projection W^P with its bias, the residual and the LayerNorm")


def branch_padded(s, out: Recorder) -> None:
    _branch_matches(s, out, True, "F_hat with masked language tokens (ignored by S_vis and by the pooling)",
                    "the property that failed: masked language tokens count nowhere, neither as keys of "
                    "S_vis nor in the mean over S_text's rows (the attention is the reference's here)")


CHECKS = [
    Check("attention: softmax(QK^T / sqrt d) V", 2.0, attention_plain),
    Check("attention with a key mask", 2.0, attention_masked),
    Check("F_hat has the shape of F_o", 1.0, branch_shape, provide=("attention",)),
    Check("eqs. 3-8, all tokens valid", 3.0, branch_unpadded, provide=("attention",)),
    Check("eqs. 3-8 with masked tokens", 2.0, branch_padded, provide=("attention",)),
]

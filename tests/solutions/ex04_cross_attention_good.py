"""A correct answer to exercise 4 (tests only)."""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F


def attention(q, k, v, kv_mask=None):
    logits = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
    if kv_mask is not None:
        logits = logits.masked_fill(~kv_mask[:, None, :], float("-inf"))
    w = torch.softmax(logits, -1)
    return w @ v, w


def cross_attention_branch(f_o, f_l, l_mask, w):
    s_vis, _ = attention(f_o @ w["o_q"].T, f_l @ w["o_k"].T, f_l @ w["o_v"].T, l_mask)
    s_txt, _ = attention(f_l @ w["l_q"].T, f_o @ w["l_k"].T, f_o @ w["l_v"].T)
    m = l_mask.double().unsqueeze(-1)
    pooled = (s_txt * m).sum(1, keepdim=True) / m.sum(1, keepdim=True)
    cat = torch.cat([s_vis, pooled.expand(-1, f_o.shape[1], -1)], -1)
    fused = cat @ w["p"].T + w["p_bias"]
    return F.layer_norm(fused + f_o, (f_o.shape[-1],), w["ln_w"], w["ln_b"])

"""Exercise 4: bidirectional cross-attention fusion (paper section III-C, eqs. 3-8). See README.md.

Use torch only. Grade with: python -m t2f_lite grade exercises/ex04_cross_attention
Shapes: f_o (B, P+1, D) visual tokens, f_l (B, T+1, D) language tokens, l_mask (B, T+1) bool.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: F401  (you will want it)


def attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor,
              kv_mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Eqs. 4 / 6: softmax(Q K^T / sqrt(d)) V; masked keys (kv_mask False) get weight 0.
    q (B, N, d), k, v (B, M, d), kv_mask (B, M) -> (out (B, N, d), weights (B, N, M))."""
    raise NotImplementedError("attention")


def cross_attention_branch(f_o: torch.Tensor, f_l: torch.Tensor, l_mask: torch.Tensor,
                           w: dict) -> torch.Tensor:
    """Eqs. 3-8 for one branch, S_text pooled over its valid rows -> F_hat (B, P+1, D)."""
    raise NotImplementedError("cross_attention_branch")

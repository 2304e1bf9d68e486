"""Exercise 9: the CUN decoder and the action (paper section III-C, eqs. 9-12). See README.md.

Use torch only. Grade with: python -m t2f_lite grade exercises/ex09_cun_decoder
Shapes: f_hat (B, P+1, D) fused tokens (t_o first, P = g*g), detail (B, C_d, 4g, 4g), logits (B, H, W).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: F401  (you will want it)


def cun_decode(f_hat: torch.Tensor, detail: torch.Tensor, w: dict, image_size: int) -> torch.Tensor:
    """phi of eqs. 9-10: fused tokens and the detail map -> logits (B, image_size, image_size)."""
    raise NotImplementedError("cun_decode")


def heatmap_and_action(logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Eqs. 9-12: logits (B, H, W) -> (Q (B, H, W), uv (B, 2) float, u = column, v = row)."""
    raise NotImplementedError("heatmap_and_action")

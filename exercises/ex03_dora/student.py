"""Exercise 3: the DoRA layer (paper section III-C; DoRA eqs. 2, 5, section 4.3). See README.md.

Use torch only. Grade with: python -m t2f_lite grade exercises/ex03_dora
Shapes: x (..., in), weight (out, in), bias (out,) or None, lora_A (r, in), lora_B (out, r),
magnitude (out,); scaling = alpha / r is a float.
"""
from __future__ import annotations

import torch


def init_magnitude(weight: torch.Tensor) -> torch.Tensor:
    """DoRA eq. 2: the magnitude m, one norm per output feature of weight (out, in) -> (out,)."""
    raise NotImplementedError("init_magnitude")


def dora_forward(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None,
                 lora_A: torch.Tensor, lora_B: torch.Tensor, magnitude: torch.Tensor,
                 scaling: float) -> torch.Tensor:
    """DoRA eq. 5 as a forward pass that never builds W', the norm detached (section 4.3).
    x (..., in) -> y (..., out)."""
    raise NotImplementedError("dora_forward")


def dora_merge(weight: torch.Tensor, lora_A: torch.Tensor, lora_B: torch.Tensor,
               magnitude: torch.Tensor, scaling: float) -> torch.Tensor:
    """DoRA eq. 5 merged: the fine-tuned weight W' -> (out, in)."""
    raise NotImplementedError("dora_merge")

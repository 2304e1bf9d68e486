"""Exercise 10: the heatmap loss of eq. 14 (paper section III-E). See README.md.

Use torch only. Grade with: python -m t2f_lite grade exercises/ex10_heatmap_bce
Shapes: uv (B, 2) pixels (u = column, v = row); maps, logits and targets (B, H, W).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: F401  (you will want it)


def gaussian_targets(uv: torch.Tensor, size: int, sigma: float | None = None) -> torch.Tensor:
    """Ground-truth heatmaps (B, size, size): a Gaussian of peak 1 at each uv; sigma None: 5 px at 224."""
    raise NotImplementedError("gaussian_targets")


def heatmap_loss(logit_pick: torch.Tensor, logit_place: torch.Tensor,
                 gt_pick: torch.Tensor, gt_place: torch.Tensor) -> torch.Tensor:
    """Eq. 14: the pick and the place heatmap losses of a batch -> a scalar tensor."""
    raise NotImplementedError("heatmap_loss")

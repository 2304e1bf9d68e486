"""Exercise 8: the sigmoid loss of SigLIP (paper section III-C; Zhai et al. 2023). See README.md.

Use torch only. Grade with: python -m t2f_lite grade exercises/ex08_sigmoid_loss
Shapes: img, txt (B, E) L2-normalised embeddings; logit_scale t' and logit_bias b are scalar
tensors; labels (B, B) of +1 / -1 or None.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: F401  (you will want it)


def sigmoid_loss(img: torch.Tensor, txt: torch.Tensor, logit_scale: torch.Tensor,
                 logit_bias: torch.Tensor, labels: torch.Tensor | None = None) -> torch.Tensor:
    """The SigLIP loss of a batch of B image-text pairs -> a scalar tensor."""
    raise NotImplementedError("sigmoid_loss")

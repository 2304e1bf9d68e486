"""A subtly wrong answer to exercise 3 (tests only): it must lose points, but not all of them.

Bug: ||V|| is NOT detached (DoRA section 4.3 ignored). Every value is right (magnitude, forward,
merge, merged vs unmerged); only the gradients of lora_A and lora_B differ.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F


def init_magnitude(weight):
    return torch.linalg.vector_norm(weight.detach(), dim=1)


def _norm(weight, lora_A, lora_B, scaling):
    return torch.linalg.vector_norm(weight + scaling * lora_B @ lora_A, dim=1)


def dora_forward(x, weight, bias, lora_A, lora_B, magnitude, scaling):
    scale = magnitude / _norm(weight, lora_A, lora_B, scaling)       # the gradient flows through ||V||
    wx = F.linear(x, weight)
    y = wx + (scale - 1) * wx + scale * scaling * F.linear(F.linear(x, lora_A), lora_B)
    return y if bias is None else y + bias


def dora_merge(weight, lora_A, lora_B, magnitude, scaling):
    v = weight + scaling * lora_B @ lora_A
    return (magnitude / _norm(weight, lora_A, lora_B, scaling)).unsqueeze(1) * v

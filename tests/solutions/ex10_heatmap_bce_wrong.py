"""A subtly wrong answer to exercise 10 (tests only): the BCE is summed over the pixels and divided by
B (eq. 15's sum read literally) instead of the library's mean over B*H*W pixels. Same minimiser, so
training on it still fits the batch; every value and gradient is H*W times too large."""
import torch
import torch.nn.functional as F


def gaussian_targets(uv, size, sigma=None):
    s = 5.0 * size / 224.0 if sigma is None else sigma
    x = torch.arange(size, dtype=torch.float32)
    gx = torch.exp(-((x[None] - uv[:, 0:1]) ** 2) / (2 * s * s))
    gy = torch.exp(-((x[None] - uv[:, 1:2]) ** 2) / (2 * s * s))
    return gy[:, :, None] * gx[:, None, :]


def heatmap_loss(logit_pick, logit_place, gt_pick, gt_place):
    b = len(logit_pick)
    return (F.binary_cross_entropy_with_logits(logit_pick, gt_pick, reduction="sum")
            + F.binary_cross_entropy_with_logits(logit_place, gt_place, reduction="sum")) / b

"""A correct answer to exercise 10, written from its README."""
import torch
import torch.nn.functional as F


def gaussian_targets(uv, size, sigma=None):
    s = 5.0 * size / 224.0 if sigma is None else sigma
    x = torch.arange(size, dtype=torch.float32)
    gx = torch.exp(-((x[None] - uv[:, 0:1]) ** 2) / (2 * s * s))        # (B, W): along the columns
    gy = torch.exp(-((x[None] - uv[:, 1:2]) ** 2) / (2 * s * s))        # (B, H): along the rows
    return gy[:, :, None] * gx[:, None, :]


def heatmap_loss(logit_pick, logit_place, gt_pick, gt_place):
    return (F.binary_cross_entropy_with_logits(logit_pick, gt_pick)
            + F.binary_cross_entropy_with_logits(logit_place, gt_place))

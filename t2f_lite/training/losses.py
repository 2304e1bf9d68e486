"""The training losses (paper section III-E): eq. 14's heatmap BCE against Gaussian targets, and the
grounding losses of the stated addition (perception/grounding.py) that keep the backbone's grounding
maps on the parts while the adapters train.

Shapes: B batch, H = W image side, g the patch grid (P = g * g patches), D the embedding width.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from t2f_lite.data.dataset import gaussian_heatmap
from t2f_lite.perception.encoder import patch_targets
from t2f_lite.perception.grounding import grounding_map


def heatmap_loss(logit_pick: torch.Tensor, logit_place: torch.Tensor,
                 gt_pick: torch.Tensor, gt_place: torch.Tensor) -> torch.Tensor:
    """Eq. 14: BCE(sigmoid(logit_pick), gt_pick) + BCE(sigmoid(logit_place), gt_place) against the
    Gaussian targets (sigma 5 px, peak 1; dataset.gaussian_heatmap); all inputs (B, H, W). The paper sums over
    pixels (eq. 15); this takes the mean over pixels and the batch (the sum divided by B*H*W: the
    same minimiser, a learning-rate-friendly scale). No pos_weight or focal weighting is used."""
    return (F.binary_cross_entropy_with_logits(logit_pick, gt_pick)
            + F.binary_cross_entropy_with_logits(logit_place, gt_place))


def heatmap_loss_floor(size: int = 224) -> float:
    """The lowest value heatmap_loss can reach: the mean binary entropy of the Gaussian targets
    (dataset.gaussian_heatmap, peak 1), twice (pick and place). A target pixel t in (0, 1) costs at
    least H(t) = -t log t - (1 - t) log(1 - t) whatever the logit; the loss curves of notebook 06
    draw this floor."""
    t = gaussian_heatmap(np.array([size / 2.0, size / 2.0]), size).astype(np.float64)
    t = t[(t > 0) & (t < 1)]
    return float(2 * np.sum(-t * np.log(t) - (1 - t) * np.log1p(-t)) / size ** 2)


def map_bce(encoder, g: torch.Tensor, uv) -> torch.Tensor:
    """The BCE, averaged over maps and patches, of grounding maps g (N, grid, grid) or (N, P) against
    the pretraining's soft patch labels (encoder.patch_targets) at pixels uv (N, 2)."""
    target = patch_targets(torch.as_tensor(np.asarray(uv, np.float32)), encoder.grid, encoder.cfg.patch).to(g.device)
    return F.binary_cross_entropy(g.flatten(1).clamp(1e-6, 1 - 1e-6), target)


def grounding_loss(model, ground: dict, pick: np.ndarray, place: np.ndarray) -> torch.Tensor:
    """Keeps the grounding maps grounded while the adapters train (config "grounding_loss" weight):
    map_bce of G_pick / G_place (B, g, g) at the demonstration's pick / place pixels (B, 2), averaged
    over both branches."""
    return (map_bce(model.encoder, ground["pick"], pick) + map_bce(model.encoder, ground["place"], place)) / 2


def part_grounding_loss(model, patches: torch.Tensor, part_ids: torch.Tensor, part_uv: np.ndarray) -> torch.Tensor:
    """The pretraining's dense term kept on while the adapters train (training setting
    "grounding_parts" k): the seen part captions of k other named keypoints per image (step.part_queries:
    ids (k B, T), keypoint-major, and their pixels (k B, 2)), scored against the image's patches
    (B, P, D) (grounding.grounding_map) -> map_bce at the keypoints' pixels. It keeps G right for
    phrases no training step uses, e.g. "the left sleeve" (the stated pretraining choice)."""
    g = grounding_map(model.encoder, patches, part_ids)                            # (k B, g, g)
    return map_bce(model.encoder, g, part_uv)

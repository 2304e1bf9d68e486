"""The training losses (paper section III-E): eq. 14's heatmap BCE against Gaussian targets, and the
grounding losses of the stated addition (perception/grounding.py) that keep the backbone's grounding
maps on the parts while the adapters train.

Shapes: B batch, H = W image side, g the patch grid (P = g * g patches), D the embedding width.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from t2f_lite.perception.encoder import patch_targets, tokenize_batch
from t2f_lite.perception.grounding import grounding_map
from t2f_lite.training.captions import extra_keypoints, garment_noun, part_caption


def heatmap_loss(logit_pick: torch.Tensor, logit_place: torch.Tensor,
                 gt_pick: torch.Tensor, gt_place: torch.Tensor) -> torch.Tensor:
    """Eq. 14: BCE(sigmoid(logit_pick), gt_pick) + BCE(sigmoid(logit_place), gt_place) against the
    Gaussian targets (sigma 5 px, peak 1; gaussian_batch); all inputs (B, H, W). The paper sums over
    pixels (eq. 15); this takes the mean over pixels and the batch (the sum divided by B*H*W: the
    same minimiser, a learning-rate-friendly scale). No pos_weight or focal weighting is used."""
    return (F.binary_cross_entropy_with_logits(logit_pick, gt_pick)
            + F.binary_cross_entropy_with_logits(logit_place, gt_place))


def gaussian_batch(uv: torch.Tensor, size: int, sigma: float | None = None) -> torch.Tensor:
    """Gaussian heatmaps (B, H, W), peak 1, sigma 5 px at 224 (dataset.gaussian_heatmap) at uv (B, 2)."""
    s = 5.0 * size / 224.0 if sigma is None else sigma
    x = torch.arange(size, dtype=torch.float32)
    gx = torch.exp(-0.5 * ((x[None] - uv[:, 0:1]) / s) ** 2)
    gy = torch.exp(-0.5 * ((x[None] - uv[:, 1:2]) / s) ** 2)
    return gy[:, :, None] * gx[:, None, :]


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


def part_grounding_loss(model, patches: torch.Tensor, demos: dict, idx: np.ndarray, k: int,
                        rng: np.random.Generator) -> torch.Tensor:
    """The pretraining's dense term kept on while the adapters train (config "grounding_parts" k):
    per image k named keypoints other than its pick and place parts (captions.extra_keypoints), each
    in a seen part caption (captions.part_caption), scored against the image's patches (B, P, D)
    (grounding.grounding_map) -> map_bce at the keypoints' pixels. It keeps
    G right for phrases no training step uses, e.g. "the left sleeve" (the stated pretraining choice)."""
    gs = [demos["garment"][i] for i in idx]
    names, uv = extra_keypoints(gs, [demos["pick_part"][i] for i in idx],
                                [demos["place_part"][i] for i in idx], demos["keypoints"][idx], k, rng)
    nouns = [garment_noun(g, rng) for g in gs]
    captions = [part_caption(names[i][j], nouns[i], rng) for j in range(k) for i in range(len(gs))]
    pids = tokenize_batch(captions, model.vocab, model.encoder.cfg.max_len).to(patches.device)  # (k B, T)
    g = grounding_map(model.encoder, patches, pids)                                # (k B, g, g)
    return map_bce(model.encoder, g, uv.transpose(1, 0, 2).reshape(-1, 2))

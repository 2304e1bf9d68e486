"""One training step of the perception module (paper section III-E): a batch of demonstrations, the
model's heatmaps, and the loss of eq. 14 with the grounding terms. train.run, `bench train` and
notebook 06 all call these two functions, so the step is written once.

- make_batch(model, demos, idx, rng, cfg): everything the step needs, drawn with rng (so a run is
  deterministic for its seed): the RGB-D input x (B, 4, H, W); instructions re-drawn in SEEN wording
  from each demonstration's (pick part, place part, garment) (language.instruction(..., "seen"):
  more seen phrasings per image, the same tasks) as token ids (B, T), each word but "and" turned
  into [UNK] with probability cfg["unk_prob"] (so the model grounds an instruction from the words it
  knows: unseen words are [UNK] at test time); the Gaussian targets of eq. 14 (B, H, W)
  (dataset.gaussian_heatmap, the one function that makes them); and, for the part grounding loss,
  cfg["grounding_parts"] = k captions per image of other named keypoints with their pixels.
- step_loss(model, batch, cfg): eq. 14 (losses.heatmap_loss) + cfg["grounding_loss"] times the
  grounding terms (losses.grounding_loss on the demonstration's pick / place patches, and
  losses.part_grounding_loss on the k other keypoints), and the parts of it as floats.

Shapes: B batch, H = W image side, T tokens, k extra keypoints per image.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from t2f_lite.data import language as L
from t2f_lite.data.dataset import gaussian_heatmap
from t2f_lite.perception.encoder import batch_rgbd, tokenize_batch
from t2f_lite.training.captions import extra_keypoints, garment_noun, part_caption
from t2f_lite.training.losses import grounding_loss, heatmap_loss, part_grounding_loss


def batch_instructions(demos: dict, idx: np.ndarray, rng: np.random.Generator) -> list[str]:
    """Seen-wording instructions for the demonstrations idx, re-drawn from their (pick, place) parts."""
    return [L.instruction(demos["pick_part"][i], demos["place_part"][i], demos["garment"][i], "seen", rng)
            for i in idx]


def word_dropout(ids: torch.Tensor, and_id: int, p: float, rng: np.random.Generator) -> torch.Tensor:
    """Each token other than [PAD] and "and" becomes [UNK] (id 1) with probability p; ids (B, T)."""
    if p <= 0:
        return ids
    drop = torch.from_numpy(rng.random(tuple(ids.shape)) < p) & (ids != 0) & (ids != and_id)
    return ids.masked_fill(drop, 1)


def part_queries(model, demos: dict, idx: np.ndarray, k: int, rng: np.random.Generator
                 ) -> tuple[torch.Tensor, np.ndarray]:
    """The part grounding loss's queries: per image k named keypoints other than its pick and place
    parts (captions.extra_keypoints), each in a seen part caption (captions.part_caption), ordered
    keypoint-major -> (token ids (k B, T), pixels (k B, 2))."""
    gs = [demos["garment"][i] for i in idx]
    names, uv = extra_keypoints(gs, [demos["pick_part"][i] for i in idx],
                                [demos["place_part"][i] for i in idx], demos["keypoints"][idx], k, rng)
    nouns = [garment_noun(g, rng) for g in gs]
    captions = [part_caption(names[i][j], nouns[i], rng) for j in range(k) for i in range(len(gs))]
    ids = tokenize_batch(captions, model.vocab, model.encoder.cfg.max_len)
    return ids, uv.transpose(1, 0, 2).reshape(-1, 2)


def make_batch(model, demos: dict, idx: np.ndarray, rng: np.random.Generator, cfg: dict) -> dict:
    """The batch of demonstrations idx (see the module docstring): {"x" (B, 4, H, W), "ids" (B, T),
    "gt_pick", "gt_place" (B, H, W) float32 tensors, "pick", "place" (B, 2) numpy pixels, and with
    cfg["grounding_parts"] = k > 0 "part_ids" (k B, T) and "part_uv" (k B, 2)}. cfg needs "unk_prob"
    and "grounding_parts" (train.TRAIN_DEFAULTS)."""
    x = batch_rgbd(demos["rgb"][idx], demos["depth"][idx])
    pick, place = demos["pick"][idx], demos["place"][idx]
    ids = word_dropout(tokenize_batch(batch_instructions(demos, idx, rng), model.vocab, model.encoder.cfg.max_len),
                       model.and_id, float(cfg["unk_prob"]), rng)
    size = x.shape[-1]
    batch = {"x": x, "ids": ids, "gt_pick": torch.from_numpy(gaussian_heatmap(pick, size)),
             "gt_place": torch.from_numpy(gaussian_heatmap(place, size)), "pick": pick, "place": place}
    k = int(cfg["grounding_parts"])
    if k > 0:
        batch["part_ids"], batch["part_uv"] = part_queries(model, demos, idx, k, rng)
    return batch


def step_loss(model, batch: dict, cfg: dict, mark: Callable[[str], None] | None = None
              ) -> tuple[torch.Tensor, dict]:
    """The loss of one batch (make_batch) and its parts {"heatmap", "grounding", "parts", "total"}
    as floats; cfg needs "grounding_loss" (the weight of both grounding terms). The batch's tensors
    go to the model's device here. mark(name), if given, is called after "encoder" (eqs. 1-8 and the
    grounding maps), "decoders" (eqs. 9-12 and the prior) and "losses" (bench train times them)."""
    mark = mark or (lambda name: None)
    dev = next(model.parameters()).device
    x = batch["x"].to(dev)
    feats = model.features(x, batch["ids"].to(dev))
    mark("encoder")
    lp, lq = model.heads(x, feats)
    mark("decoders")
    ground = feats[-1]
    heat = heatmap_loss(lp, lq, batch["gt_pick"].to(dev), batch["gt_place"].to(dev))
    w = float(cfg["grounding_loss"])
    zero = heat.new_zeros(())
    ground_term = grounding_loss(model, ground, batch["pick"], batch["place"]) if w > 0 else zero
    parts_term = part_grounding_loss(model, ground["patches"], batch["part_ids"].to(dev), batch["part_uv"]) \
        if w > 0 and "part_ids" in batch else zero
    total = heat + w * (ground_term + parts_term)
    mark("losses")
    return total, {"heatmap": float(heat.detach()), "grounding": float(ground_term.detach()),
                   "parts": float(parts_term.detach()), "total": float(total.detach())}

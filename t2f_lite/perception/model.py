"""The visual perception module M_V assembled (paper section III-C, Figure 3): frozen SigLIP-lite with
DoRA on the query and value projections of every attention layer, the fusion of eqs. 2-8 and the two
CUN decoders of eqs. 9-12 (which also read the backbone's grounding maps, grounding.py, a stated
addition); `predict` is the policy the evaluation protocol calls.

A checkpoint (save_model / load_model) is a plain dict loadable with torch.load(weights_only=True):
{"format": FORMAT, "config": {...}, "state_dict": {...}, "meta": {...}}; the config is enough to
rebuild the network (build_model), so a checkpoint stands alone. Two ship in t2f_lite/assets/, each
with its model card (<name>.json: how it was made, the commands, its figures):
- "benchmark": trained without the unseen-task combinations and the unseen wording; every SI / UI /
  UT figure comes from it (`evaluate` uses it by default);
- "full": the product, trained on every sub-task the planner can write (the unseen-task
  combinations and open pairs of named parts included); the default of `run`, `demo` and `predict`.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from t2f_lite.data import language as L
from t2f_lite.io import load_torch, save_torch
from t2f_lite.perception.decoder import CUNDecoder, DetailStem, action_pixel
from t2f_lite.perception.encoder import EncoderConfig, SigLIPLite, batch_rgbd, tokenize_batch
from t2f_lite.perception.fusion import Fusion
from t2f_lite.perception.grounding import caption_word_mask, grounding_map, phrase_ids
from t2f_lite.perception.peft import inject_adapters, remove_adapters, trainable_parameters
from t2f_lite.sim.camera import CAMERA_HEIGHT_M

FORMAT = "t2f_lite.perception/1"
ASSETS = Path(__file__).resolve().parents[1] / "assets"
CHECKPOINTS = {"benchmark": ASSETS / "benchmark.pt", "full": ASSETS / "full.pt"}
DEFAULT_CHECKPOINT = "full"        # what run, demo and predict use; evaluate uses "benchmark"
# the architecture of the shipped checkpoints (tests/test_model.py checks that DEFAULT_CONFIG is the
# benchmark checkpoint's config): what builds and runs the model, and nothing of how it was trained
# (training/train.py TRAIN_DEFAULTS holds that, recorded in a checkpoint's meta). `train` with no
# option trains this model. prior: the grounding prior's weight at inference (grounding_prior);
# mirror_detail: the detail stem's mirror-blind features (decoder.DetailStem).
DEFAULT_CONFIG = {"encoder": EncoderConfig().to_dict(), "peft": "dora", "r": 4, "alpha": 8.0,
                  "fusion": "cross", "d_h": 16, "channels": 16, "context": 5, "prior": 4.0,
                  "mirror_detail": True}
DEFAULT_BACKBONE = "benchmark"     # train's encoder: the frozen SigLIP-lite inside this checkpoint
PRIOR_FLOOR = 1e-4          # log G is clamped at log(1e-4): the prior can lower a logit by <= 9.2 * prior


def segment_masks(ids: torch.Tensor, and_id: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Section III-C: split token ids (B, T) at the first "and" -> (pick_mask, place_mask) (B, T) bool,
    the valid tokens before and after it. A row without "and" raises a ValueError."""
    is_and = ids == and_id
    if not bool(is_and.any(1).all()):
        raise ValueError("an instruction has no 'and' token separating the pick and place phrases")
    first = is_and.int().argmax(1, keepdim=True)                     # (B, 1)
    pos = torch.arange(ids.shape[1], device=ids.device).unsqueeze(0)
    valid = ids != 0
    return valid & (pos < first), valid & (pos > first)


def grounding_prior(logits: torch.Tensor, g: torch.Tensor, weight: float) -> torch.Tensor:
    """The grounding prior (a stated addition, grounding.py): decoder logits (B, H, W) plus
    weight * log G, G (B, g, g) bilinearly upsampled to H x W and floored at PRIOR_FLOOR, so that
    sigmoid(heatmap) is proportional to sigmoid(decoder) * G^weight where the decoder is unsure: a
    product of experts, the backbone's "where is the part" and the decoder's "exactly which pixel"."""
    up = nn.functional.interpolate(g.unsqueeze(1), size=logits.shape[-2:], mode="bilinear",
                                   align_corners=False).squeeze(1)
    return logits + weight * up.clamp_min(PRIOR_FLOOR).log()


class PerceptionModel(nn.Module):
    """encoder (SigLIPLite), fusion (Fusion), detail stem and decoders pick / place (CUNDecoder).

    forward(x (B, 4, H, W), ids (B, T)) = heads(x, features(x, ids)) -> (logit_pick (B, H, W),
    logit_place (B, H, W)) [and, with return_grounding, the grounding dict of features()]. With
    config "prior" > 0 the logits include the grounding prior (grounding_prior).
    """

    def __init__(self, config: dict) -> None:
        super().__init__()
        self.config = config
        enc = EncoderConfig(**config["encoder"])
        self.encoder = SigLIPLite(enc)
        # the vocabulary travels with the checkpoint, so a later change of language.py cannot
        # silently re-map its token ids
        self.vocab = list(config.get("vocab") or L.build_vocab())
        if len(self.vocab) != enc.vocab_size:
            raise ValueError(f"vocabulary of {len(self.vocab)} words does not match the encoder's "
                             f"embedding of {enc.vocab_size} (was the backbone pretrained with "
                             "another language.py?)")
        self.and_id = self.vocab.index(L.AND)
        self.fusion = Fusion(enc.dim, config["d_h"], config["fusion"])
        self.detail = DetailStem(4, config["channels"], config["context"], bool(config["mirror_detail"]))
        self.prior = float(config["prior"])
        if self.prior < 0 or not np.isfinite(self.prior):
            raise ValueError(f"config 'prior' must be a finite weight >= 0, got {config.get('prior')!r}")
        self.pick_decoder = CUNDecoder(enc.dim, self.encoder.grid, enc.image_size, config["channels"],
                                       config["channels"], 1)
        self.place_decoder = CUNDecoder(enc.dim, self.encoder.grid, enc.image_size, config["channels"],
                                        config["channels"], 1)
        self.register_buffer("caption_words", caption_word_mask(self.vocab), persistent=False)

    def features(self, x: torch.Tensor, ids: torch.Tensor, return_weights: bool = False):
        """Eqs. 1-8: (F_hat_pick, F_hat_place) (B, P+1, D) [, attention weights], and as the last
        element the grounding maps {"pick", "place"} (B, g, g) with the image features they were
        scored against, "patches" f_o (B, P, D) (losses.part_grounding_loss scores more phrases)."""
        pick_mask, place_mask = segment_masks(ids, self.and_id)
        f_o = self.encoder.encode_image(x)                                  # eq. 1, image
        # one text-tower pass for the instruction and the two noun phrases (rows are independent)
        b = ids.shape[0]
        pids = torch.cat([phrase_ids(ids, m, self.caption_words) for m in (pick_mask, place_mask)])
        f_all = self.encoder.encode_text(torch.cat([ids, pids]))            # eq. 1, text (3B, T, D)
        fused = self.fusion(f_o, f_all[:b], pick_mask, place_mask, return_weights)
        g_pick, g_place = grounding_map(self.encoder, f_o, pids, f_all[b:]).chunk(2)
        return (*fused, {"pick": g_pick, "place": g_place, "patches": f_o})

    def heads(self, x: torch.Tensor, feats: tuple) -> tuple[torch.Tensor, torch.Tensor]:
        """Eqs. 9-12 on features(x, ids): the detail stem, both CUN decoders reading their grounding
        maps, and the grounding prior (config "prior" > 0) -> logits (pick, place), each (B, H, W)."""
        ground, detail = feats[-1], self.detail(x)
        logits = (self.pick_decoder(feats[0], detail, ground["pick"]),
                  self.place_decoder(feats[1], detail, ground["place"]))
        if self.prior > 0:
            logits = (grounding_prior(logits[0], ground["pick"], self.prior),
                      grounding_prior(logits[1], ground["place"], self.prior))
        return logits

    def forward(self, x: torch.Tensor, ids: torch.Tensor, return_grounding: bool = False):
        feats = self.features(x, ids)
        logits = self.heads(x, feats)
        return (*logits, feats[-1]) if return_grounding else logits


def build_model(config: dict | None = None, backbone: dict | None = None, seed: int = 0) -> PerceptionModel:
    """A perception model from a config (DEFAULT_CONFIG keys), the encoder weights from `backbone`
    (a SigLIPLite state dict, e.g. from pretrain.py; None = random), adapters injected into the
    encoder (config["peft"] in none | lora | ia3 | dora | full), everything else trainable."""
    cfg = {**DEFAULT_CONFIG, **(config or {})}
    cfg["encoder"] = {**DEFAULT_CONFIG["encoder"], **cfg.get("encoder", {})}
    cfg.setdefault("vocab", L.build_vocab())
    torch.manual_seed(seed)
    model = PerceptionModel(cfg)
    if backbone is not None:
        model.encoder.load_state_dict(backbone)
    inject_adapters(model.encoder, cfg["peft"], r=cfg["r"], alpha=cfg["alpha"])
    return model


def trainable_fraction(model: nn.Module) -> float:
    """Trainable parameters as a percentage of all parameters."""
    t, n = trainable_parameters(model)
    return 100.0 * t / n


def save_model(model: PerceptionModel, path: str | os.PathLike, meta: dict | None = None,
               extra: dict | None = None) -> Path:
    """Write a self-contained checkpoint atomically (config + full state dict + meta), with the
    entries of `extra` beside them (train.py's "train_state")."""
    return save_torch(path, {"format": FORMAT, "config": model.config,
                             "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
                             "meta": meta or {}, **(extra or {})})


def checkpoint_path(checkpoint: str | os.PathLike | None = None) -> Path:
    """The file of a checkpoint: "benchmark" or "full" (the shipped ones, CHECKPOINTS), None for
    DEFAULT_CHECKPOINT, or a path. FileNotFoundError names what is missing and what is allowed."""
    if checkpoint is None:
        checkpoint = DEFAULT_CHECKPOINT
    if isinstance(checkpoint, str) and checkpoint in CHECKPOINTS:
        path = CHECKPOINTS[checkpoint]
        if not path.is_file():
            raise FileNotFoundError(f"the shipped {checkpoint} checkpoint {path} is missing (it ships with "
                                    "the package; its model card beside it says how to make it)")
        return path
    path = Path(checkpoint)
    if not path.is_file():
        raise FileNotFoundError(f"no perception checkpoint at {path}; give a path or one of "
                                f"{', '.join(CHECKPOINTS)}")
    return path


def load_model(checkpoint: str | os.PathLike | None = None) -> PerceptionModel:
    """Load a checkpoint ("benchmark", "full", a path, or None for DEFAULT_CHECKPOINT) with
    weights_only=True.

    A missing file raises FileNotFoundError; a damaged one or one that is not a perception
    checkpoint raises ValueError naming the file."""
    path = checkpoint_path(checkpoint)
    ckpt = load_torch(path)
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise ValueError(f"{path} is not a t2f_lite perception checkpoint (expected format {FORMAT!r})")
    config, state = ckpt.get("config"), ckpt.get("state_dict")
    if not isinstance(config, dict) or not isinstance(state, dict) or \
            not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"checkpoint {path} is damaged: it needs a 'config' dict and a 'state_dict' of "
                         f"tensors (python -m t2f_lite train writes both)")
    missing = sorted(set(DEFAULT_CONFIG) - set(config))
    if missing:
        raise ValueError(f"checkpoint {path} has an incomplete config: no {', '.join(missing)} (a checkpoint "
                         f"needs the architecture, every key of DEFAULT_CONFIG: {', '.join(DEFAULT_CONFIG)})")
    unknown = sorted(set(config) - set(DEFAULT_CONFIG) - {"vocab"})
    if unknown:
        raise ValueError(f"checkpoint {path} has config keys that are not architecture: {', '.join(unknown)} "
                         f"(allowed: {', '.join(DEFAULT_CONFIG)}, vocab; training settings such as loss weights "
                         "belong in the checkpoint's meta)")
    try:
        model = build_model(config)
    except (TypeError, ValueError, RuntimeError, KeyError) as exc:
        raise ValueError(f"checkpoint {path} has a config this version cannot build: "
                         f"{type(exc).__name__}: {str(exc)[:200]}") from None
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise ValueError(f"checkpoint {path} does not match its config: {str(exc)[:300]}") from None
    bad = [k for k, v in state.items() if v.is_floating_point() and not torch.isfinite(v).all()]
    if bad:
        raise ValueError(f"checkpoint {path} is damaged: non-finite weights in {', '.join(bad[:3])}"
                         + (f" and {len(bad) - 3} more" if len(bad) > 3 else ""))
    model.meta = ckpt.get("meta", {})
    model.path = path
    return model.eval()


_CACHE: dict = {}


def cached_model(checkpoint: str | os.PathLike | None = None) -> PerceptionModel:
    """load_model(checkpoint) once per process and checkpoint file (run, demo and predict share it)."""
    key = str(checkpoint_path(checkpoint).resolve())
    if key not in _CACHE:
        _CACHE[key] = load_model(checkpoint)
    return _CACHE[key]


def frozen_backbone(checkpoint: str | os.PathLike | None = DEFAULT_BACKBONE) -> tuple[dict, dict]:
    """(encoder config, SigLIP-lite state dict) of a perception checkpoint's frozen encoder, the
    backbone it was trained from (section III-C: the pretrained encoder stays frozen; only the DoRA
    adapters on top of it train): the checkpoint's encoder with its adapters removed
    (peft.remove_adapters), in the format pretrain.load_backbone returns. train's default
    backbone is the benchmark checkpoint's (DEFAULT_BACKBONE); the full checkpoint shares it."""
    encoder = remove_adapters(load_model(checkpoint).encoder)
    return encoder.cfg.to_dict(), {k: v.detach().clone() for k, v in encoder.state_dict().items()}


def _check_inputs(model: PerceptionModel, rgb, depth, instruction) -> None:
    s = model.encoder.cfg.image_size
    if not isinstance(rgb, np.ndarray) or rgb.shape != (s, s, 3) or rgb.dtype != np.uint8:
        got = f"{rgb.shape} {rgb.dtype}" if isinstance(rgb, np.ndarray) else type(rgb).__name__
        raise ValueError(f"predict: rgb must be a ({s}, {s}, 3) uint8 array, got {got}")
    if not isinstance(depth, np.ndarray) or depth.shape != (s, s) or depth.dtype.kind != "f":
        got = f"{depth.shape} {depth.dtype}" if isinstance(depth, np.ndarray) else type(depth).__name__
        raise ValueError(f"predict: depth must be a ({s}, {s}) float array in metres, got {got}")
    if not np.all(np.isfinite(depth)):
        raise ValueError("predict: depth contains NaN or infinite values")
    if depth.min() <= 0 or depth.max() > 2 * CAMERA_HEIGHT_M:
        raise ValueError(f"predict: depth must be metres along the optical axis in "
                         f"(0, {2 * CAMERA_HEIGHT_M:g}] (the table is at {CAMERA_HEIGHT_M:g} m), "
                         f"got [{depth.min():.3g}, {depth.max():.3g}]")
    L.split_instruction(instruction)        # a ValueError if there is no "and"


@torch.no_grad()
def predict(model: PerceptionModel | str | os.PathLike | None, rgb: np.ndarray, depth: np.ndarray,
            instruction: str) -> dict:
    """The perception module on one observation (section III-C, eqs. 1-12).

    model: a PerceptionModel, or a checkpoint for cached_model ("benchmark", "full", a path, or None
    for the default, the full checkpoint). rgb (H, W, 3) uint8, depth (H, W) float metres,
    instruction "Grasp the ... and place it ...".
    Returns {"pick": (u, v), "place": (u, v)} float pixels (u = column, v = row; the argmax of eqs.
    11-12 refined to sub-pixel precision, decoder.action_pixel) and
    {"heat_pick", "heat_place"}: the sigmoid heatmaps (H, W) float32 numpy arrays.
    """
    if not isinstance(model, PerceptionModel):
        model = cached_model(model)
    _check_inputs(model, rgb, depth, instruction)
    model.eval()
    dev = next(model.parameters()).device
    x = batch_rgbd(rgb[None], depth[None]).to(dev)
    ids = tokenize_batch([instruction], model.vocab, model.encoder.cfg.max_len)
    ids = ids[:, :max(1, int((ids != 0).sum()))].to(dev)   # drop the trailing [PAD] columns: masked anyway
    lp, lq = model(x, ids)
    hp, hq = torch.sigmoid(lp).cpu(), torch.sigmoid(lq).cpu()
    pick, place = action_pixel(hp)[0], action_pixel(hq)[0]
    return {"pick": (float(pick[0]), float(pick[1])), "place": (float(place[0]), float(place[1])),
            "heat_pick": hp[0].numpy(), "heat_place": hq[0].numpy()}


def model_policy(model: PerceptionModel | str | os.PathLike | None = None) -> Callable:
    """The protocol's policy: (rgb, depth, instruction) -> (pick (u, v), place (u, v)) pixels.
    model: a PerceptionModel or a checkpoint for load_model (None: the default, full)."""
    model = model if isinstance(model, PerceptionModel) else load_model(model)

    def policy(rgb: np.ndarray, depth: np.ndarray, instruction: str):
        out = predict(model, rgb, depth, instruction)
        return out["pick"], out["place"]

    return policy

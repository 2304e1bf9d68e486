"""Pretraining SigLIP-lite on image-text pairs made by the simulator (the stand-in for SigLIP2's
web-scale pretraining; paper section III-C "a contrastive vision-language encoder pretrained on
large-scale image-caption pairs"), then the encoder is frozen for training (train.py). The command
line is `python -m t2f_lite pretrain` (commands/pretrain.py); measured runs: docs/experiments.md.

The pairs (a stated choice; see encoder.py): every image is a TRAINING demonstration of dataset.py
(seen tasks only; unseen-task steps are never stored there). Its captions (captions.py) use seen
phrasings only:
- a global caption "the <garment>", paired with the whole image; in a batch, images of the same
  garment kind count as positives of each other (the SigLIP / CLIP loss);
- dense part captions, each paired with the patches around its keypoint's pixel: the patch-phrase
  term of encoder.dense_phrase_loss, which teaches where "the top left corner" is. An image's part
  captions are its demonstration's pick part, its place part and N_EXTRA_PARTS other named
  keypoints of the garment drawn at random (their pixels are stored in the dataset,
  dataset.keypoint_pixels).
An ARGUABLE CHOICE, stated here and beside the results (README "Data splits"): the backbone is told
where every part of a training image is, including parts that no training step picks or places,
e.g. "the left sleeve" (only the unseen TSF step picks it) and "the right waist" (only the unseen TF
step places on it). That is the kind of knowledge SigLIP2 brings from web-scale captions in the
paper; it is a description of one part, never an action. No unseen synonym, no unseen template and
no pick/place pairing appears: a caption names one part, never forms an instruction, and
captions.caption_words_are_seen checks every caption made. (Captions of the steps' parts only, and
outcome images, were measured and dropped: docs/experiments.md.)

Checkpoints: `out` is written atomically every `save_every` steps and at the end: {"format",
"config", "state_dict", "optimizer", "step", "loss_kind", "seed", "elapsed_s", "history"}; running
again with the same `out` resumes from it. Deterministic for a given seed and step count on CPU
(batches are drawn from numpy generators seeded by (seed, step)).
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import torch

from t2f_lite.data import language as L
from t2f_lite.data.dataset import check_train_split
from t2f_lite.io import load_torch, save_torch
from t2f_lite.perception.encoder import (
    EncoderConfig,
    SigLIPLite,
    batch_rgbd,
    dense_phrase_loss,
    patch_targets,
    sigmoid_loss,
    softmax_loss,
    tokenize_batch,
)
from t2f_lite.training.captions import extra_keypoints, make_captions
from t2f_lite.training.options import check_run_options, progress_bar

FORMAT = "t2f_lite.siglip_lite/1"
GARMENTS = ("towel", "tshirt", "trousers")
N_EXTRA_PARTS = 3


def pretrain_loss(enc: SigLIPLite, x: torch.Tensor, glob: list[str], parts: list[list[str]],
                  uv: torch.Tensor, garment_ids: torch.Tensor, kind: str = "sigmoid"
                  ) -> tuple[torch.Tensor, dict]:
    """Global image-caption loss + dense patch-phrase loss for a batch x (B, 4, H, W): glob B global
    captions, parts K lists of B part captions, uv (B, K, 2) the parts' pixels."""
    cfg = enc.cfg
    f_o = enc.encode_image(x)                                                  # (B, P, D)
    ids_g = tokenize_batch(glob, enc_vocab(), cfg.max_len)
    ids_p = tokenize_batch([c for cs in parts for c in cs], enc_vocab(), cfg.max_len)
    img = enc.image_embedding(f_o)
    txt = enc.text_embedding(enc.encode_text(ids_g), ids_g)
    same = garment_ids[:, None] == garment_ids[None, :]
    if kind == "sigmoid":
        g_loss = sigmoid_loss(img, txt, enc.logit_scale, enc.logit_bias, 2.0 * same.float() - 1.0)
    elif kind == "softmax":
        g_loss = softmax_loss(img, txt, enc.logit_scale, same)
    else:
        raise ValueError(f"loss must be 'sigmoid' or 'softmax', got {kind!r}")
    b, k = len(x), len(parts)
    ph = enc.text_embedding(enc.encode_text(ids_p), ids_p)                      # (K B, E)
    ph = ph.view(k, b, -1).transpose(0, 1)                                     # (B, K, E)
    target = patch_targets(uv, enc.grid, cfg.patch)                            # (B, K, P)
    d_loss = dense_phrase_loss(enc.patch_embedding(f_o), ph, target, enc.dense_scale, enc.dense_bias,
                               kind)
    return g_loss + d_loss, {"global": float(g_loss.detach()), "dense": float(d_loss.detach())}


_VOCAB: list[str] | None = None


def enc_vocab() -> list[str]:
    global _VOCAB
    if _VOCAB is None:
        _VOCAB = L.build_vocab()
    return _VOCAB


def run(demos: dict, out: str | os.PathLike, steps: int = 600, seed: int = 0, loss: str = "sigmoid",
        batch: int = 32, lr: float = 1e-3, config: EncoderConfig | None = None, save_every: int = 50,
        progress: bool = True, threads: int = 2) -> dict:
    """Pretrain (or resume) SigLIP-lite for `steps` steps on training demonstrations (demos.py);
    returns the final checkpoint dict (also written to `out`). Every image's part captions are its
    pick part, its place part and N_EXTRA_PARTS other named keypoints (the module docstring)."""
    check_run_options(steps=steps, batch=batch, lr=lr, save_every=save_every, threads=threads, seed=seed)
    check_train_split(demos, "pretraining")
    if "keypoints" not in demos:
        raise ValueError("pretraining's part captions need the demonstrations' keypoint pixels ('keypoints'); make "
                         "them with dataset.make_shard / `python -m t2f_lite dataset`")
    torch.set_num_threads(threads)
    out = Path(out)
    torch.manual_seed(seed)
    enc = SigLIPLite(config or EncoderConfig())
    opt = torch.optim.AdamW(enc.parameters(), lr=lr, weight_decay=1e-4)
    step, elapsed, history = 0, 0.0, []
    if out.is_file():
        ck = load_torch(out)
        if ck.get("format") != FORMAT:
            raise ValueError(f"{out} exists and is not a SigLIP-lite checkpoint; choose another --out")
        if (ck["loss_kind"], ck["seed"]) != (loss, seed):
            raise ValueError(f"{out} was pretrained with loss={ck['loss_kind']} seed={ck['seed']}; resuming "
                             f"with loss={loss} seed={seed} would mix runs")
        enc = SigLIPLite(EncoderConfig(**ck["config"]))
        enc.load_state_dict(ck["state_dict"])
        opt = torch.optim.AdamW(enc.parameters(), lr=lr, weight_decay=1e-4)
        opt.load_state_dict(ck["optimizer"])
        step, elapsed, history = ck["step"], ck["elapsed_s"], ck["history"]
    n = len(demos["rgb"])
    bar = progress_bar(steps, "pretrain", progress, initial=step)
    t0 = time.perf_counter() - elapsed

    def checkpoint() -> dict:
        ck = {"format": FORMAT, "config": enc.cfg.to_dict(), "state_dict": enc.state_dict(),
              "optimizer": opt.state_dict(), "step": step, "loss_kind": loss, "seed": seed,
              "elapsed_s": time.perf_counter() - t0, "history": history}
        save_torch(out, ck)
        return ck

    enc.train()
    gid = {g: i for i, g in enumerate(GARMENTS)}
    while step < steps:
        rng = np.random.default_rng([seed, step, 1])
        idx = np.sort(rng.choice(n, size=min(batch, n), replace=False))
        x = batch_rgbd(demos["rgb"][idx], demos["depth"][idx])
        gs = [demos["garment"][i] for i in idx]
        ps, qs = [demos["pick_part"][i] for i in idx], [demos["place_part"][i] for i in idx]
        uv = np.stack([demos["pick"][idx], demos["place"][idx]], 1)            # (B, 2, 2)
        extra, extra_uv = extra_keypoints(gs, ps, qs, demos["keypoints"][idx], N_EXTRA_PARTS, rng)
        uv = np.concatenate([uv, extra_uv], 1)                                  # (B, 2 + k, 2)
        glob, *parts = make_captions(gs, ps, qs, rng, extra)
        l, parts = pretrain_loss(enc, x, glob, parts, torch.from_numpy(uv),
                                 torch.tensor([gid[g] for g in gs]), loss)
        opt.zero_grad(set_to_none=True)
        l.backward()
        opt.step()
        step += 1
        history.append([step, float(l.detach()), parts["global"], parts["dense"]])
        bar.update(1)
        bar.set_postfix(loss=f"{float(l.detach()):.3f}", dense=f"{parts['dense']:.3f}")
        if step % save_every == 0:
            checkpoint()
    bar.close()
    return checkpoint()


def load_backbone(path: str | os.PathLike) -> tuple[dict, dict]:
    """(encoder config dict, state dict) of a pretrained SigLIP-lite checkpoint."""
    ck = load_torch(path)
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise ValueError(f"{path} is not a SigLIP-lite checkpoint (expected format {FORMAT!r})")
    return ck["config"], ck["state_dict"]



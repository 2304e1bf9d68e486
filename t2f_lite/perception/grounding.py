"""Phrase grounding maps: the backbone's own answer to "where is the <part>?", handed to the heatmap
decoders (a stated addition to the paper's section III-C: always part of the model; the model config's
"prior" and the training settings "grounding_loss" and "grounding_parts", train.TRAIN_DEFAULTS, are
on in the shipped checkpoints and train's defaults).

SigLIP-lite is pretrained (pretrain.py) with a dense patch-phrase term: the caption "the left sleeve
of the T-shirt" scores high against the patches around the left sleeve (encoder.dense_phrase_loss).
The paper's cross-attention (fusion.py, eqs. 3-8) learns its projections W^Q, W^K from the training
tasks alone, and on our small data it learns shortcuts: "sleeve" is only ever picked on the right in
training, so the unseen task "grasp the left sleeve" lands on the right one.
The grounding map reuses the pretrained patch-phrase score:

    phrase(segment)  = the segment's noun-phrase words (the words of the pretraining part captions:
                       "the", "of", "'s", the seen part and garment words), left-aligned (B, T)
    G(segment)       = sigmoid(exp(t'_dense) <text_embedding(phrase), patch_embedding(f_o)> + b_dense)
                       (B, g, g), one map per branch (pick, place)

Each CUN decoder reads its branch's map as one more input channel at 56 x 56 (decoder.CUNDecoder,
`ground_channels`). The verb ("grasp", "put it on") is dropped because the pretraining captions
describe parts and never contain one; words of unseen wording are [UNK] and dropped too.

G runs through the model's own encoder, DoRA adapters included, so training the adapters for the
heatmaps alone moves G off the parts. `grounding_loss` (training/losses.py, training setting
"grounding_loss", default 1) keeps G on the demonstration's pick / place patches: the pretraining's
dense term, applied to the training instructions' noun phrases.

The grounding prior (model config "prior" w, `train --set prior=W`, default 4; model.grounding_prior):
the decoders' logits get w * log G added (G upsampled to the image, floored at 1e-4), so the heatmap
is the product of two experts, sigmoid(heatmap) ~ sigmoid(decoder) * G^w: G says which part, the
decoder which pixel.
Why it composes where the channel does not: in training, wherever G is low (the left sleeve, for
"the right sleeve") the product is low whatever the decoder says, so the BCE no longer teaches the
decoder to suppress the other sleeve; the shortcut "sleeve -> the right one" is explained away by G
instead of being learnt. The part grounding loss (training setting "grounding_parts" k, `train --set
grounding_parts=K`, default 3; losses.part_grounding_loss) keeps the pretraining's dense term on while the adapters
train: k other keypoints per image, in seen part captions, against their patches, so that G stays
right for phrases no training step uses ("the left sleeve"). A larger prior weight composes better
and fits the seen tasks more slowly: G is a 16-px grid, so a strong prior pulls the argmax towards
patch centres until the decoder compensates.
What G cannot do: two parts about one patch apart (TF's unseen place, "the right waist" of the
trousers folded lengthwise, beside the left one) get one peak between them.

The measured runs of every variant (the map channel, a gate tried and dropped, the losses, the prior
weights): docs/experiments.md.

Shapes: B batch, T tokens, P = g * g patches, E the embedding width.
"""
from __future__ import annotations

import torch

from t2f_lite.data import language as L

POSSESSIVE = "s"            # "the towel's corner" tokenizes to ... "towel", "s", "corner"


def caption_words() -> set[str]:
    """The words a pretraining part caption can contain (captions.PART_FORMS with seen phrasings)."""
    words = {"the", "of", POSSESSIVE}
    for v in L.PARTS.values():
        for p in v["seen"]:
            words.update(L.words(p))
    for v in L.GARMENT_WORDS.values():
        for g in v["seen"]:
            words.update(L.words(g))
    return words


def caption_word_mask(vocab: list[str]) -> torch.Tensor:
    """(V,) bool: True for the vocabulary entries that are caption words."""
    keep = caption_words()
    return torch.tensor([w in keep for w in vocab], dtype=torch.bool)


def phrase_ids(ids: torch.Tensor, segment: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
    """The noun phrase of a segment: ids (B, T) int64, segment (B, T) bool (model.segment_masks),
    keep (V,) bool (caption_word_mask) -> (B, T) ids holding the segment's caption words in order,
    left-aligned, [PAD] = 0 after them."""
    if ids.shape != segment.shape:
        raise ValueError(f"phrase_ids: ids {tuple(ids.shape)} and segment mask {tuple(segment.shape)} "
                         "must have the same shape (B, T)")
    chosen = segment & keep[ids]
    t = ids.shape[1]
    pos = torch.arange(t).expand_as(ids)
    order = torch.where(chosen, pos, pos + t).argsort(1)                # chosen tokens first, in order
    return ids.gather(1, order) * chosen.gather(1, order)


def grounding_map(encoder, f_o: torch.Tensor, pids: torch.Tensor,
                  f_p: torch.Tensor | None = None) -> torch.Tensor:
    """G = sigmoid(dense logits) of phrases pids (K B, T) against patches f_o (B, P, D) of the same
    images (phrase k * B + b belongs to image b: K phrases per image, e.g. pick and place), with the
    encoder's pretrained dense heads -> (K B, g, g) in [0, 1]. f_p (K B, T, D): the phrases' text
    features if already computed (model.features batches them with the instruction); else the text
    tower runs here, over the columns up to the longest (left-aligned) phrase only."""
    b = f_o.shape[0]
    if pids.shape[0] % b:
        raise ValueError(f"grounding_map: {pids.shape[0]} phrases for {b} images; expected K * {b}")
    if f_p is None:
        pids = pids[:, :max(1, int((pids != 0).sum(1).max()))]
        f_p = encoder.encode_text(pids)
    ph = encoder.text_embedding(f_p, pids)                                         # (K B, E)
    patches = encoder.patch_embedding(f_o)                                         # (B, P, E)
    ph = ph.reshape(-1, b, ph.shape[-1])                                            # (K, B, E)
    logits = encoder.dense_scale.exp() * torch.einsum("kbe,bpe->kbp", ph, patches) + encoder.dense_bias
    g = encoder.grid
    return torch.sigmoid(logits).reshape(-1, g, g)

"""The pretraining captions (a stand-in for SigLIP2's web captions; paper section III-C): seen-wording
descriptions of a garment and of its named parts, for the sigmoid pretraining (pretrain.py) and the
part grounding loss (losses.part_grounding_loss).

- a global caption "the <garment>" (a seen garment noun), paired with the whole image;
- part captions "the <part> of the <garment>" / "the <garment>'s <part>" / "the <part>" (PART_FORMS,
  seen phrasings of language.PARTS), each paired with the patches around its keypoint's pixel.

A caption names one part, never forms an instruction; every caption made is checked to use seen
words only (caption_words_are_seen). Which parts get captions is pretrain.py's choice (stated there).
"""
from __future__ import annotations

import numpy as np

from t2f_lite.data import language as L
from t2f_lite.sim.garments import keypoint_names

SEEN_WORDS = set(L.seen_lexicon())
PART_FORMS = ("the {part} of the {noun}", "the {noun}'s {part}", "the {part}")


def caption_words_are_seen(text: str) -> bool:
    """True if every word of a caption is in the seen lexicon (the pretraining rule)."""
    return all(w in SEEN_WORDS for w in L.words(text))


def _choose(options, rng: np.random.Generator) -> str:
    return options[int(rng.integers(len(options)))]


def garment_noun(garment: str, rng: np.random.Generator) -> str:
    """A seen noun of a garment kind (language.GARMENT_WORDS[garment]["seen"]), e.g. "towel"."""
    return _choose(L.GARMENT_WORDS[garment]["seen"], rng)


def part_caption(part: str, noun: str, rng: np.random.Generator) -> str:
    """A seen-wording caption of one part of a garment, e.g. "the upper left corner of the towel"."""
    return _choose(PART_FORMS, rng).format(part=_choose(L.PARTS[part]["seen"], rng), noun=noun)


def make_captions(garments: list[str], pick_parts: list[str], place_parts: list[str],
                  rng: np.random.Generator, extra_parts: list[list[str]] | None = None
                  ) -> tuple[list[str], ...]:
    """Seen-wording captions for a batch of B images: (global, pick-part, place-part, extra 1, ...,
    extra k) lists of B strings; extra_parts (B lists of k part names) adds k part captions per image."""
    k = len(extra_parts[0]) if extra_parts else 0
    glob, parts = [], [[] for _ in range(2 + k)]
    for i, (g, p, q) in enumerate(zip(garments, pick_parts, place_parts)):
        noun = garment_noun(g, rng)
        glob.append(f"the {noun}")
        for j, part in enumerate([p, q] + (list(extra_parts[i]) if k else [])):
            parts[j].append(part_caption(part, noun, rng))
    for c in glob + [c for cs in parts for c in cs]:
        if not caption_words_are_seen(c):          # a guard, never expected to fire
            raise AssertionError(f"pretraining caption with an unseen word: {c!r}")
    return (glob, *parts)


def extra_keypoints(garments: list[str], pick_parts: list[str], place_parts: list[str],
                    keypoints: np.ndarray, k: int, rng: np.random.Generator
                    ) -> tuple[list[list[str]], np.ndarray]:
    """For captions="keypoints": per image, k named keypoints of its garment other than the pick and
    place parts, drawn without replacement, and their pixels. keypoints (B, N_KEYPOINTS, 2) in
    garments.keypoint_names order -> (B lists of k names, (B, k, 2) float32 pixels)."""
    names, uv = [], np.empty((len(garments), k, 2), np.float32)
    for i, (g, p, q) in enumerate(zip(garments, pick_parts, place_parts)):
        kp = keypoint_names(g)
        others = [j for j, n in enumerate(kp) if n not in (p, q)]
        pick = rng.choice(len(others), size=k, replace=False)
        names.append([kp[others[j]] for j in pick])
        uv[i] = keypoints[i, [others[j] for j in pick]]
    return names, uv

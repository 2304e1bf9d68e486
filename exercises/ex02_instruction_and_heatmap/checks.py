"""Checks of exercise 2 (the instruction splitter, section III-C, and the Gaussian target, section
III-E), worth 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's own
t2f_lite.data.language.split_instruction and t2f_lite.data.dataset.gaussian_heatmap) on instructions
drawn with seeded generators from t2f_lite.data.language and on seeded heatmap centres, and records
what it returns; the grader compares the two records (t2f_lite/grading.py).
"""
from __future__ import annotations

import types

import numpy as np

from t2f_lite.data import dataset, language
from t2f_lite.data.tasks import TASKS
from t2f_lite.grading import Check, Recorder

REFERENCE = types.SimpleNamespace(split_instruction=language.split_instruction,
                                  gaussian_heatmap=dataset.gaussian_heatmap)


SPLIT_HINT = ("the property that failed: the split is at the first 'and' that is a word of its own, in "
              "any letter case, and the segments are stripped; look at word boundaries (README, "
              "'What to implement')")
HEAT_HINT = ("the property that failed: a Gaussian of peak 1 centred at (u, v), u the column and v the "
             "row; look at which axis is which and at sigma (notebook 02, 'Derive')")


def _split(s, out: Recorder, text: str) -> None:
    out.equal(s.split_instruction(text), what=f"split_instruction({text!r})", hint=SPLIT_HINT)


def _instructions(seed: int, n: int, wording: str) -> list[str]:
    """n instructions of the five tasks' sub-tasks (plans and variants) in a wording."""
    rng = np.random.default_rng(seed)
    steps = [(t.garment, s) for t in TASKS.values() for s in t.steps + sum(t.variants, ())]
    out = []
    for _ in range(n):
        g, s = steps[int(rng.integers(len(steps)))]
        out.append(language.instruction(s.pick, s.place, g, wording, rng))
    return out


def split_matches_reference(s, out: Recorder) -> None:
    texts = [language.instruction("top_left", "bottom_right", "towel")]
    texts += _instructions(1, 40, "seen") + _instructions(2, 20, "unseen")
    for text in texts:
        _split(s, out, text)


def split_edge_cases(s, out: Recorder) -> None:
    texts = [
        "Grab the left-hand sleeve and put it on the band",            # "and" inside words
        "Grasp the left waistband of the trousers and place it to the right waistband",
        "Take the sandy hand towel and move it to the Andes",
        "GRASP THE TOP LEFT CORNER OF THE TOWEL AND PLACE IT TO THE CENTRE",  # capitals
        "Grasp the collar of the shirt And put it on the bottom hem",
        "Grasp the centre and place it to the top and then wait",       # the first "and" wins
        "  Pick up the left leg of the pants   and   move it to the right leg  ",  # spaces
        "Grasp the handle and, carefully, place it to the middle",       # punctuation after "and"
    ]
    for text in texts:
        _split(s, out, text)


def split_without_and_raises(s, out: Recorder) -> None:
    for text in ["Grasp the top left corner of the towel", "Grasp the left waistband of the trousers",
                 "Put the hand towel on the band", "Fold the candle", "", "   "]:
        out.raises(ValueError, s.split_instruction, text, what=f"split_instruction({text!r})",
                   hint="a text without a standalone 'and' (or an empty one) has no place segment; "
                        "look at 'and' inside words and at empty text")


def _check_heatmap(s, out: Recorder, uv, size: int, sigma_px=None) -> None:
    args = (np.array(uv, dtype=np.float64), size) if sigma_px is None else (np.array(uv, dtype=np.float64), size, sigma_px)
    got = s.gaussian_heatmap(*args)
    what = f"gaussian_heatmap(uv={tuple(float(x) for x in uv)}, size={size}" + \
        ("" if sigma_px is None else f", sigma_px={sigma_px}") + ")"
    dtype = str(got.dtype) if isinstance(got, np.ndarray) else type(got).__name__
    out.equal(dtype, what=f"the dtype of {what}", hint="a heatmap is float32 (np.float32)")
    out.close(got, atol=1e-6, rtol=1e-5, what=what, hint=HEAT_HINT if sigma_px is not None or size == 224 else
              "the property that failed: sigma is given in pixels at 224 and scales with the image size "
              "(README); look at sigma for this size")


def heatmap_matches_reference_224(s, out: Recorder) -> None:
    rng = np.random.default_rng(3)
    centres = [(111.5, 111.5), (112.0, 112.0), (40.0, 180.0)]          # centre, integer, off-centre
    centres += [tuple(rng.uniform(0, 223, 2)) for _ in range(5)]         # fractional
    for uv in centres:
        _check_heatmap(s, out, uv, 224)


def heatmap_scales_with_size(s, out: Recorder) -> None:
    rng = np.random.default_rng(4)
    for size in (64, 112, 100, 448):
        for uv in [((size - 1) / 2, (size - 1) / 2), tuple(rng.uniform(0, size - 1, 2))]:
            _check_heatmap(s, out, uv, size)


def heatmap_edges_and_given_sigma(s, out: Recorder) -> None:
    _check_heatmap(s, out, (0.0, 223.0), 224)          # a corner pixel: half the bump is off the image
    _check_heatmap(s, out, (223.6, 0.25), 224)
    _check_heatmap(s, out, (-2.0, 50.0), 224)           # just beyond the border: only the tail shows
    _check_heatmap(s, out, (30.3, 70.8), 224, 2.0)
    _check_heatmap(s, out, (30.3, 70.8), 112, 7.5)
    h = s.gaussian_heatmap(np.array([17.0, 90.0]), 128)
    if not isinstance(h, np.ndarray) or h.shape != (128, 128):
        raise AssertionError(f"gaussian_heatmap(..., size=128) should be a (128, 128) array, got "
                             f"{getattr(h, 'shape', type(h).__name__)}")
    out.close(float(h[90, 17]), atol=1e-6, what="the peak h[90, 17] of gaussian_heatmap((17, 90), 128) "
                                                "(is the row v and the column u?)")
    for bad in ([np.nan, 3.0], [5.0, np.inf]):
        out.raises(ValueError, s.gaussian_heatmap, np.array(bad), 224, what=f"gaussian_heatmap(uv={bad})",
                   hint="a NaN or infinite centre must be refused, not turned into a NaN map")


CHECKS = [
    Check("split_instruction matches the reference", 2.0, split_matches_reference),
    Check("split_instruction edge cases (hand, AND, spaces)", 2.0, split_edge_cases),
    Check("split_instruction without 'and' raises ValueError", 1.0, split_without_and_raises),
    Check("gaussian_heatmap matches the reference at 224", 2.0, heatmap_matches_reference_224),
    Check("gaussian_heatmap sigma scales with the size", 1.5, heatmap_scales_with_size),
    Check("gaussian_heatmap edges, given sigma, bad centre", 1.5, heatmap_edges_and_given_sigma),
]

"""Checks of exercise 8 (the sigmoid loss of SigLIP, paper section III-C), 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's own
t2f_lite.perception.encoder.sigmoid_loss) on seeded normalised embeddings and records what it
returns; the grader compares the two records (t2f_lite/grading.py). Every call gets copies of the
inputs. Each check isolates one part of the loss: one pair (the logit alone), a batch (the labels and
the normalisation), given labels, the gradients of t' and b, large logits.
"""
from __future__ import annotations

import math
import types

import torch
import torch.nn.functional as F

from t2f_lite.grading import Check, Recorder
from t2f_lite.perception import encoder

REFERENCE = types.SimpleNamespace(sigmoid_loss=encoder.sigmoid_loss)


def _embeddings(seed: int, b: int, e: int = 16):
    g = torch.Generator().manual_seed(seed)
    img = F.normalize(torch.randn(b, e, generator=g, dtype=torch.float64), dim=-1)
    txt = F.normalize(img + 0.8 * torch.randn(b, e, generator=g, dtype=torch.float64), dim=-1)
    return img, txt


def _t(x: float) -> torch.Tensor:
    return torch.tensor(x, dtype=torch.float64)


def _value(value, what: str) -> float:
    if value is None:
        raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
    if not isinstance(value, torch.Tensor) or value.numel() != 1:
        raise AssertionError(f"{what} should be a scalar torch.Tensor, got {type(value).__name__} "
                             f"{tuple(getattr(value, 'shape', ()))}")
    return float(value.detach())


def one_pair(s, out: Recorder) -> None:
    for seed, (scale, bias) in enumerate([(math.log(10.0), -10.0), (0.0, 0.0), (math.log(3.0), 2.0)]):
        img, txt = _embeddings(seed, 1)
        got = s.sigmoid_loss(img.clone(), txt.clone(), _t(scale), _t(bias))
        out.close(_value(got, "sigmoid_loss"), atol=1e-9, rtol=1e-7,
                  what=f"the loss of a batch of one pair, t' = {scale:.3g}, b = {bias:g}",
                  hint="the property that failed: with one pair there is one logit, exp(t') times the "
                       "cosine plus b, and one positive label; look at how t' enters (it is a log-scale)")


def batch_diagonal(s, out: Recorder) -> None:
    for seed, b in enumerate((4, 8, 5)):
        img, txt = _embeddings(10 + seed, b)
        got = s.sigmoid_loss(img.clone(), txt.clone(), _t(math.log(10.0)), _t(-10.0))
        out.close(_value(got, "sigmoid_loss"), atol=1e-9, rtol=1e-7,
                  what=f"the loss of a batch of {b} pairs (labels None)",
                  hint="the property that failed (a batch of one is right): every image-text pair is a "
                       "binary problem, positive on the diagonal only, and the sum over all B^2 pairs is "
                       "divided by B, not B^2 (SigLIP, section 3.1; notebook 03, section 3)")


def given_labels(s, out: Recorder) -> None:
    img, txt = _embeddings(20, 6)
    caption = torch.tensor([0, 1, 0, 2, 1, 3])                 # captions 0 and 1 repeat in the batch
    labels = 2.0 * (caption[:, None] == caption[None, :]).double() - 1.0
    got = s.sigmoid_loss(img.clone(), txt.clone(), _t(math.log(10.0)), _t(-10.0), labels.clone())
    out.close(_value(got, "sigmoid_loss"), atol=1e-9, rtol=1e-7,
              what="the loss with labels (B, B) where two captions repeat",
              hint="the property that failed: a given labels matrix replaces the diagonal one; a pair "
                   "of images with the same caption is positive")


def gradients(s, out: Recorder) -> None:
    img, txt = _embeddings(30, 6)
    scale = _t(math.log(10.0)).requires_grad_(True)
    bias = _t(-10.0).requires_grad_(True)
    x = img.clone().requires_grad_(True)
    loss = s.sigmoid_loss(x, txt.clone(), scale, bias)
    _value(loss, "sigmoid_loss")
    if not loss.requires_grad:
        raise AssertionError("the loss does not depend on t', b and the embeddings through autograd "
                             "(was something detached, or turned into a float?)")
    loss.backward()
    for name, t in (("t'", scale), ("b", bias), ("the image embeddings", x)):
        if t.grad is None:
            raise AssertionError(f"no gradient reached {name}: the loss must be differentiable in it")
        out.close(t.grad, atol=1e-8, rtol=1e-6, what=f"the gradient of the loss with respect to {name}",
                  hint="the property that failed: the loss must train the temperature t' and the bias b "
                       "as well as the towers; look at how t' and b enter the logits")


def large_logits(s, out: Recorder) -> None:
    img, txt = _embeddings(40, 6)
    for scale, bias in [(math.log(200.0), -100.0), (math.log(1000.0), 0.0)]:
        got = s.sigmoid_loss(img.clone(), txt.clone(), _t(scale), _t(bias))
        out.close(_value(got, "sigmoid_loss"), atol=1e-6, rtol=1e-7,
                  what=f"the loss with logits in the hundreds (exp(t') = {math.exp(scale):.0f}, b = {bias:g})",
                  hint="the property that failed: a finite loss for large |logits|; the log of a "
                       "sigmoid that rounds to 0 is -inf (torch has a log-sigmoid that does not round)")


CHECKS = [
    Check("one pair: the logit exp(t') <x, y> + b", 2.0, one_pair),
    Check("a batch: labels and normalisation", 3.0, batch_diagonal),
    Check("given labels (repeated captions)", 2.0, given_labels),
    Check("gradients of t', b and the embeddings", 1.5, gradients),
    Check("large logits stay finite", 1.5, large_logits),
]

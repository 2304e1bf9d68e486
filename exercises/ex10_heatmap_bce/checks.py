"""Checks of exercise 10 (the heatmap loss of eq. 14, paper section III-E), 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's
t2f_lite.data.dataset.gaussian_heatmap, its one target function, which answers in numpy, and
t2f_lite.training.losses.heatmap_loss) on seeded pixels and logits and records
what it returns; the grader compares the two records (t2f_lite/grading.py). The loss checks take
their targets from t2f_lite.data.dataset.gaussian_heatmap, so a wrong target costs only the target
checks. The last check trains a tiny model with the student's own loss and asks for a property:
the loss falls below a stated value in a stated number of steps.
"""
from __future__ import annotations

import types

import numpy as np
import torch

from t2f_lite.data import dataset
from t2f_lite.grading import Check, Recorder
from t2f_lite.training import losses

REFERENCE = types.SimpleNamespace(gaussian_targets=dataset.gaussian_heatmap, heatmap_loss=losses.heatmap_loss)

# building the first torch optimizer imports torch's compiler stack (seconds); do it once here, where
# the grader loads these checks, so that every check's process starts with it loaded
torch.optim.Adam([torch.zeros(1, requires_grad=True)])

OVERFIT_STEPS, OVERFIT_SIZE, OVERFIT_SIGMA, OVERFIT_LEFT = 150, 32, 2.0, 0.01


def _value(value, what: str) -> torch.Tensor:
    if value is None:
        raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
    if isinstance(value, np.ndarray):               # the reference's targets (dataset.gaussian_heatmap)
        value = torch.from_numpy(value)
    if not isinstance(value, torch.Tensor):
        raise AssertionError(f"{what} should be a torch.Tensor, got {type(value).__name__}")
    return value.detach().double()


def _uv(seed: int, b: int, size: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, 2, generator=g) * (size - 1)


def _targets(uv: torch.Tensor, size: int, sigma=None) -> torch.Tensor:
    """Ground truth for the loss checks, written here (the reference's formula, not its code), so a
    wrong gaussian_targets costs only the target checks: (B, size, size) float32."""
    s = 5.0 * size / 224.0 if sigma is None else float(sigma)
    x = torch.arange(size, dtype=torch.float64)
    gx = torch.exp(-0.5 * ((x[None] - uv[:, 0:1].double()) / s) ** 2)
    gy = torch.exp(-0.5 * ((x[None] - uv[:, 1:2].double()) / s) ** 2)
    return (gy[:, :, None] * gx[:, None, :]).float()


def _logits(seed: int, b: int, size: int, scale: float = 3.0) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(50 + seed)
    return (scale * torch.randn(b, size, size, generator=g), scale * torch.randn(b, size, size, generator=g))


def targets_224(s, out: Recorder) -> None:
    uv = _uv(0, 4, 224)
    uv[0] = torch.tensor([111.5, 40.25])
    out.close(_value(s.gaussian_targets(uv.clone(), 224), "gaussian_targets"), atol=1e-6,
              what="gaussian_targets (4, 224, 224) at fractional pixels",
              hint="the property that failed: one Gaussian of peak 1 per row of uv, sigma 5 px at 224, "
                   "u the column and v the row (section III-E; notebook 06, 'Derive')")


def targets_sizes(s, out: Recorder) -> None:
    for seed, size, sigma in [(1, 64, None), (2, 112, None), (3, 48, 3.0)]:
        uv = _uv(seed, 3, size)
        out.close(_value(s.gaussian_targets(uv.clone(), size, sigma), "gaussian_targets"), atol=1e-6,
                  what=f"gaussian_targets at size {size}, sigma {sigma}",
                  hint="the property that failed: sigma None is 5 px at 224 in proportion to the size; a "
                       "given sigma is used as is")


def loss_matches(s, out: Recorder) -> None:
    for seed, (b, size) in enumerate([(2, 32), (3, 56), (1, 224)]):
        lp, ll = _logits(seed, b, size)
        gp, gl = _targets(_uv(10 + seed, b, size), size), _targets(_uv(20 + seed, b, size), size)
        got = s.heatmap_loss(lp.clone(), ll.clone(), gp.clone(), gl.clone())
        out.close(_value(got, "heatmap_loss"), atol=1e-6, rtol=1e-5,
                  what=f"heatmap_loss of a batch of {b} pairs of {size} x {size} maps",
                  hint="the property that failed: eq. 14, the pick term plus the place term, each a "
                       "binary cross-entropy of sigmoid(logits) against the soft targets, averaged over "
                       "the B*H*W pixels (README: the library's scale)")


def loss_stable(s, out: Recorder) -> None:
    """A property of the student's own loss: finite, with finite gradients, for logits in the hundreds."""
    lp, ll = _logits(5, 2, 32, scale=300.0)
    gp, gl = _targets(_uv(30, 2, 32), 32), _targets(_uv(31, 2, 32), 32)
    lp.requires_grad_(True)
    got = s.heatmap_loss(lp, ll.clone(), gp.clone(), gl.clone())
    value = _value(got, "heatmap_loss")
    finite = bool(torch.isfinite(value).all())
    if finite and got.requires_grad:
        got.backward()
        finite = lp.grad is not None and bool(torch.isfinite(lp.grad).all())
    out.equal(finite, what="the loss and its gradient are finite for logits in the hundreds",
              hint="the property that failed: the log of a sigmoid that rounds to 0 or 1 is infinite; "
                   "work with the logits, not the probabilities")


def loss_gradient(s, out: Recorder) -> None:
    lp, ll = _logits(6, 2, 24)
    gp, gl = _targets(_uv(40, 2, 24), 24), _targets(_uv(41, 2, 24), 24)
    lp.requires_grad_(True)
    ll.requires_grad_(True)
    loss = s.heatmap_loss(lp, ll, gp, gl)
    if not (isinstance(loss, torch.Tensor) and loss.requires_grad):
        raise AssertionError("heatmap_loss does not depend on the logits through autograd")
    loss.backward()
    for name, t in (("pick", lp), ("place", ll)):
        out.close(t.grad, atol=1e-9, rtol=1e-5, what=f"the gradient of the loss with respect to the {name} logits",
                  hint="the property that failed: the gradient reaching the logits; look at the "
                       "reduction (a mean over the B*H*W pixels of each branch) and at where the sigmoid is")


def overfit_one_batch(s, out: Recorder) -> None:
    """Train a tiny model (one free logit per pixel of two pick and two place maps, Adam) with the
    implementation's own loss for OVERFIT_STEPS steps: the loss must come within OVERFIT_LEFT of the way
    from its start to its floor (its value at the targets themselves: the targets' entropy), a
    scale-free property, and the maps must peak at the targets' pixels."""
    torch.manual_seed(0)
    size, b = OVERFIT_SIZE, 2
    uv_p = torch.tensor([[7.0, 20.0], [25.0, 9.0]])
    uv_l = torch.tensor([[16.0, 16.0], [3.0, 28.0]])
    gp, gl = _targets(uv_p, size, OVERFIT_SIGMA), _targets(uv_l, size, OVERFIT_SIGMA)
    eps = 1e-6
    at_target = lambda g: torch.log(g.clamp(eps, 1 - eps)) - torch.log1p(-g.clamp(eps, 1 - eps))  # noqa: E731
    floor = float(_value(s.heatmap_loss(at_target(gp), at_target(gl), gp, gl), "heatmap_loss"))
    lp = torch.zeros(b, size, size, requires_grad=True)
    ll = torch.zeros(b, size, size, requires_grad=True)
    start = float(_value(s.heatmap_loss(lp, ll, gp, gl), "heatmap_loss"))
    opt = torch.optim.Adam([lp, ll], lr=0.5)
    for _ in range(OVERFIT_STEPS):
        opt.zero_grad()
        loss = s.heatmap_loss(lp, ll, gp, gl)
        if not (isinstance(loss, torch.Tensor) and loss.requires_grad):
            raise AssertionError("heatmap_loss does not depend on the logits through autograd: nothing can train")
        loss.backward()
        opt.step()
    final = float(_value(s.heatmap_loss(lp, ll, gp, gl), "heatmap_loss"))
    left = (final - floor) / (start - floor) if start - floor > 0 else float("nan")
    out.below(left, OVERFIT_LEFT,
              what=f"the part of the loss above its floor left after {OVERFIT_STEPS} Adam steps on one "
                   f"batch (2 + 2 maps of {size} x {size}), (final - floor) / (start - floor)",
              hint=f"the property that failed: training on your loss must bring it to within "
                   f"{OVERFIT_LEFT:g} of the way from its start to its floor (the loss at the targets "
                   "themselves, their entropy); look at the gradient your loss gives the logits")
    peak = lambda m: torch.stack([m.flatten(1).argmax(1) % size, m.flatten(1).argmax(1) // size], 1)  # noqa: E731
    out.equal([peak(lp.detach()).tolist(), peak(ll.detach()).tolist()], what="the trained maps' peak pixels (u, v)",
              hint="the property that failed: after training, each map peaks at its target pixel")


CHECKS = [
    Check("gaussian_targets at 224", 1.5, targets_224),
    Check("gaussian_targets at other sizes and sigmas", 1.5, targets_sizes),
    Check("heatmap_loss matches eq. 14", 2.0, loss_matches),
    Check("heatmap_loss is finite for confident logits", 1.0, loss_stable),
    Check("heatmap_loss gradients", 1.0, loss_gradient),
    Check("overfitting one batch", 3.0, overfit_one_batch),
]

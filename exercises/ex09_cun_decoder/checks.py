"""Checks of exercise 9 (the CUN decoder and the action, paper section III-C, eqs. 9-12), 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's own
t2f_lite.perception.decoder, its CUNDecoder loaded with the check's weights and argmax_pixel) on
seeded float64 tokens, detail maps and weights, and records what it returns; the grader compares the
two records (t2f_lite/grading.py). The action checks start from the check's own logits, so a wrong
decoder costs only the decoder's checks.
"""
from __future__ import annotations

import types

import torch

from t2f_lite.grading import Check, Recorder
from t2f_lite.perception import decoder

D, C, CD = 8, 6, 5


def _decode(f_hat: torch.Tensor, detail: torch.Tensor, w: dict, image_size: int) -> torch.Tensor:
    """The library's CUNDecoder with the weights `w` (1x1 convolutions as matrices)."""
    grid = int(round((f_hat.shape[1] - 1) ** 0.5))
    net = decoder.CUNDecoder(f_hat.shape[2], grid, image_size, channels=w["conv1_w"].shape[0],
                             detail_channels=detail.shape[1]).double()
    with torch.no_grad():
        for k in ("conv1", "conv2", "conv3", "conv4"):
            getattr(net, k).weight.copy_(w[k + "_w"][:, :, None, None])
            getattr(net, k).bias.copy_(w[k + "_b"])
    return net(f_hat, detail)


REFERENCE = types.SimpleNamespace(
    cun_decode=_decode,
    heatmap_and_action=lambda logits: (torch.sigmoid(logits), decoder.argmax_pixel(torch.sigmoid(logits))))


def _weights(seed: int) -> dict:
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g, dtype=torch.float64) / 2  # noqa: E731
    return {"conv1_w": r(C, D), "conv1_b": r(C), "conv2_w": r(C, C + CD), "conv2_b": r(C),
            "conv3_w": r(C, C), "conv3_b": r(C), "conv4_w": r(1, C), "conv4_b": r(1)}


def _inputs(seed: int, b: int = 2, grid: int = 4):
    g = torch.Generator().manual_seed(100 + seed)
    f_hat = torch.randn(b, grid * grid + 1, D, generator=g, dtype=torch.float64)
    detail = torch.randn(b, CD, 4 * grid, 4 * grid, generator=g, dtype=torch.float64)
    return f_hat, detail


def _value(value, what: str):
    if value is None:
        raise AssertionError(f"{what} is None: did the function forget to `return` its answer?")
    if not isinstance(value, torch.Tensor):
        raise AssertionError(f"{what} should be a torch.Tensor, got {type(value).__name__}")
    return value.detach().double()


def _call(s, seed: int, grid: int = 4, image_size: int = 32, **change):
    f_hat, detail = _inputs(seed, grid=grid)
    w = _weights(seed)
    f_hat = change.get("f_hat", f_hat)
    return _value(s.cun_decode(f_hat.clone(), detail.clone(), {k: t.clone() for k, t in w.items()},
                               image_size), "cun_decode")


DECODE_HINT = ("the property that failed: phi (eqs. 9-10) on the reference's tokens and weights; look at "
               "the token grid (row-major), the order of the concatenation and the bilinear "
               "upsampling's align_corners (README, steps 1-4)")


def decode_shape(s, out: Recorder) -> None:
    got = _call(s, 0)
    out.equal(list(got.shape), what="the shape of cun_decode's logits",
              hint="the logits are (B, H, W): one map per batch entry at the image size, no channel axis")


def decode_matches(s, out: Recorder) -> None:
    for seed in range(3):
        out.close(_call(s, seed), atol=1e-9, what=f"the logits (B, 32, 32) of cun_decode (seed {seed})",
                  hint=DECODE_HINT)


def t_o_is_dropped(s, out: Recorder) -> None:
    """Changing only the t_o row must not change the logits: a property of the student's decoder."""
    f_hat, _ = _inputs(5)
    a = _call(s, 5)
    moved = f_hat.clone()
    moved[:, 0] += 10.0
    b = _call(s, 5, f_hat=moved)
    out.close(b - a, atol=1e-9, what="the change of the logits when only the t_o token changes (it should be 0)",
              hint="the property that failed: the decoder reads the P patch tokens only; the first row "
                   "of F_hat is t_o")


def patch_grid_layout(s, out: Recorder) -> None:
    """Another grid size and image size: the reshape and both upsamplings follow the sizes."""
    out.close(_call(s, 7, grid=3, image_size=24), atol=1e-9, what="the logits (B, 24, 24) of a 3 x 3 grid",
              hint="the property that failed: phi at other sizes, g from the token count, 4g from the "
                   "detail map, H from image_size (if the 4 x 4 check fails too, start there)")


def _logits(seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(200 + seed)
    return 3 * torch.randn(3, 20, 28, generator=g, dtype=torch.float64)      # H != W: a swap shows


def action(s, out: Recorder) -> None:
    for seed in range(3):
        got = s.heatmap_and_action(_logits(seed).clone())
        if not (isinstance(got, tuple) and len(got) == 2):
            raise AssertionError("heatmap_and_action should return a pair (Q, uv)")
        out.close(_value(got[0], "Q"), atol=1e-12, what="Q of eqs. 9-10 (B, H, W)",
                  hint="the property that failed: Q is the sigmoid of the logits, pixel by pixel")
        out.close(_value(got[1], "uv"), atol=0, what="the action pixels uv (B, 2) of eqs. 11-12",
                  hint="the property that failed: uv is the pixel of the maximum of each Q, u the "
                       "column and v the row (the maps here are 20 rows x 28 columns)")


def bad_token_count(s, out: Recorder) -> None:
    f_hat, detail = _inputs(9)
    out.raises(ValueError, s.cun_decode, f_hat[:, 1:].clone(), detail.clone(), _weights(9), 32,
               what="cun_decode of 16 tokens (t_o missing: 16 is not g*g + 1)",
               hint="a token count that is not g*g + 1 must be refused with ValueError, not reshaped")


CHECKS = [
    Check("logits have the shape (B, H, W)", 1.0, decode_shape),
    Check("phi of eqs. 9-10 matches the reference", 3.0, decode_matches),
    Check("the t_o token does not reach the logits", 1.0, t_o_is_dropped),
    Check("another grid and image size", 2.0, patch_grid_layout),
    Check("eqs. 9-12: Q and the argmax pixel (u, v)", 2.0, action),
    Check("a wrong token count raises ValueError", 1.0, bad_token_count),
]

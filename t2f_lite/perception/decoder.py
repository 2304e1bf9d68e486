"""Action decoding (paper section III-C, eqs. 9-12); the training loss of eq. 14 is in
training/losses.py.

Two identical CUN decoders (Convolutional Upsampling Networks), one per branch, map the fused visual
tokens F_hat (B, P+1, D) to logits (B, H, W): the t_o row is dropped, the P tokens are reshaped to
their g x g patch grid (B, D, g, g), and stacked 1x1 convolutions alternate with bilinear upsampling:

    1x1 conv D -> C, GELU                              at g x g (14 x 14)
    bilinear upsampling x 4, concatenate the detail map -> 4g x 4g (56 x 56), C + C_d channels
    1x1 conv -> C, GELU, 1x1 conv C -> C, GELU, 1x1 conv C -> 1     logits at 56 x 56
    bilinear upsampling x 4                            -> H x W (224 x 224)

Stated choice (not in the paper): a shallow detail map (DetailStem, shared by both decoders) is
concatenated before the 56 x 56 convolutions. A bilinear interpolation of a 14 x 14 map peaks at a
grid node, 16 px = 6.4 cm apart, far coarser than the 1.25 cm success radius; the paper's SigLIP2
sees 384 px images through a large model, ours sees 16-px patches through a tiny one. The detail map
comes from two small convolutions on the RGB-D input at stride 4 (receptive field 12 px: edges and
corners of the cloth), so the 1x1 decoder combines "which part" (fused tokens) with "exactly where"
(local appearance). Every decoder layer is still a 1x1 convolution with bilinear upsampling.

A corner is a local feature, but the middle of an edge, the end of a sleeve or the centre of a towel
is not: with the 12-px stem alone the heatmap of "the bottom middle" is a ridge along the whole bottom
edge (measured: docs/experiments.md). So the stem continues with `context` residual context
blocks (after Yu and Koltun's dilated context module; depthwise-separable to stay inside the 5 %
trainable budget): a depthwise 3x3 convolution with dilation 1, 2, 4, 8, 16, ..., a 1x1 convolution,
GELU, added back. Five blocks see about 250 px, a whole garment, so the map can say "halfway along
this edge". The stem is instruction-independent and shared by the two decoders (config key
"context": the number of blocks, 5 in the shipped checkpoints).

Stated addition (grounding.py; the perception model always uses it, ground_channels = 1): each
decoder also reads its branch's grounding map G (B, g, g), the pretrained backbone's patch-phrase
score of the segment's noun phrase, upsampled to 56 x 56 and concatenated beside the detail map
(one more channel of conv2).

Stated choice (config "mirror_detail", on in the shipped checkpoints): every kernel of the stem is made
left-right symmetric (each convolution uses (w + w flipped left-right) / 2), so the detail map is
mirror-equivariant: stem(mirror(x)) = mirror(stem(x)) exactly. The stem then describes local shape
("the tip of a sleeve", "a top corner on the straight side") the same way in a scene and in its
mirror image, and "which one, left or right" can only come from the instruction through the fused
tokens and the grounding map, which are patch-level and far apart for every left/right pair of parts.
The unseen tasks are mirror images of seen ones at the pixel level (the left sleeve's tip is the
right sleeve's tip mirrored); this bias lets the decoder's pixel precision carry over without any
mirrored training data (which would contain the unseen combinations). Same parameters and cost.

Eqs. 9-10: Q = sigmoid(phi(F_hat)) (H, W); eqs. 11-12: a = argmax Q (returned as (u, v) pixels,
u = column, v = row). Stated choice: `predict` then refines the argmax to sub-pixel precision, the
centroid of Q - min(Q) in a 13 x 13 window around it (`refine_pixel`). The logits live on a 56 x 56
grid and a bilinear interpolation peaks at a grid node, so the bare argmax is quantised to 4 px
(1.6 cm), more than the 1.25 cm success radius allows.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def conv(layer: nn.Conv2d, x: torch.Tensor, mirror: bool = False) -> torch.Tensor:
    """layer(x), with mirror=True through the left-right symmetric kernel (w + w.flip(-1)) / 2, so
    that conv(layer, x.flip(-1), True) = conv(layer, x, True).flip(-1) when the padding is symmetric
    and the stride divides the width (the detail stem's "mirror_detail" option)."""
    if not mirror:
        return layer(x)
    w = 0.5 * (layer.weight + layer.weight.flip(-1))
    return F.conv2d(x, w, layer.bias, layer.stride, layer.padding, layer.dilation, layer.groups)


class ContextBlock(nn.Module):
    """x + GELU(conv1x1(depthwise 3x3 conv, dilation d)(x)): (B, C, h, w) -> (B, C, h, w)."""

    def __init__(self, channels: int, dilation: int, mirror: bool = False) -> None:
        super().__init__()
        self.mirror = mirror
        self.depthwise = nn.Conv2d(channels, channels, 3, padding=dilation, dilation=dilation,
                                   groups=channels)
        self.pointwise = nn.Conv2d(channels, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + F.gelu(self.pointwise(conv(self.depthwise, x, self.mirror)))


class DetailStem(nn.Module):
    """Appearance at 4-px resolution: x (B, 4, H, W) -> (B, C_d, H/4, W/4).

    A 4x4 stride-4 convolution then a 3x3 convolution (receptive field 12 px), GELU after each,
    then `context` ContextBlocks with dilations 1, 2, 4, ... (see the module docstring). With
    mirror=True every kernel is left-right symmetric: stem(x.flip(-1)) = stem(x).flip(-1) for
    widths divisible by 4.
    """

    def __init__(self, in_channels: int = 4, channels: int = 16, context: int = 0,
                 mirror: bool = False) -> None:
        super().__init__()
        if context < 0:
            raise ValueError(f"DetailStem: context must be >= 0 blocks, got {context}")
        self.channels = channels
        self.mirror = mirror
        self.patch = nn.Conv2d(in_channels, channels, 4, stride=4)
        self.local = nn.Conv2d(channels, channels, 3, padding=1)
        self.context = nn.Sequential(*[ContextBlock(channels, 2 ** i, mirror) for i in range(context)])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.gelu(conv(self.local, F.gelu(conv(self.patch, x, self.mirror)), self.mirror))
        return self.context(x)


class CUNDecoder(nn.Module):
    """phi of eqs. 9-10: fused tokens (B, P+1, D) and the detail map (B, C_d, 4g, 4g) -> logits
    (B, H, W). See the module docstring. With ground_channels = 1, forward also takes the branch's
    grounding map G (B, g, g) in [0, 1] (grounding.py), which, upsampled, is concatenated beside
    the detail map."""

    def __init__(self, dim: int, grid: int, image_size: int, channels: int = 16,
                 detail_channels: int = 16, ground_channels: int = 0) -> None:
        super().__init__()
        self.grid, self.image_size = grid, image_size
        self.c = channels
        self.ground_channels = ground_channels
        self.conv1 = nn.Conv2d(dim, channels, 1)
        self.conv2 = nn.Conv2d(channels + detail_channels + ground_channels, channels, 1)
        self.conv3 = nn.Conv2d(channels, channels, 1)
        self.conv4 = nn.Conv2d(channels, 1, 1)

    def forward(self, f_hat: torch.Tensor, detail: torch.Tensor,
                ground: torch.Tensor | None = None) -> torch.Tensor:
        b, n, d = f_hat.shape
        if n != self.grid * self.grid + 1:
            raise ValueError(f"CUNDecoder: expected {self.grid * self.grid + 1} tokens (t_o + patches), "
                             f"got {n}")
        if (ground is not None) != bool(self.ground_channels):
            raise ValueError(f"CUNDecoder: built with ground_channels={self.ground_channels}, "
                             f"called {'with' if ground is not None else 'without'} a grounding map")
        x = f_hat[:, 1:].transpose(1, 2).reshape(b, d, self.grid, self.grid)   # (B, D, g, g)
        x = F.gelu(self.conv1(x))
        x = F.interpolate(x, size=detail.shape[-2:], mode="bilinear", align_corners=False)
        extra = [detail]
        if ground is not None:                                                  # (B, g, g) -> (B, 1, 4g, 4g)
            extra.append(F.interpolate(ground.unsqueeze(1), size=detail.shape[-2:], mode="bilinear",
                                       align_corners=False))
        x = F.gelu(self.conv2(torch.cat([x, *extra], 1)))                       # (B, C, 4g, 4g)
        x = self.conv4(F.gelu(self.conv3(x)))                                   # (B, 1, 4g, 4g)
        x = F.interpolate(x, size=(self.image_size, self.image_size), mode="bilinear",
                          align_corners=False)
        return x[:, 0]                                                          # (B, H, W)


def argmax_pixel(heat: torch.Tensor) -> torch.Tensor:
    """Eqs. 11-12: the pixel of the maximum of each map (B, H, W) -> (B, 2) float (u = col, v = row)."""
    b, h, w = heat.shape
    idx = heat.reshape(b, -1).argmax(1)
    return torch.stack([(idx % w).float(), (idx // w).float()], 1)


def action_pixel(heat: torch.Tensor) -> torch.Tensor:
    """The action pixels (B, 2) (u, v) of heatmaps (B, H, W): the argmax of eqs. 11-12, refined to
    sub-pixel precision (refine_pixel). What model.predict returns."""
    return refine_pixel(heat, argmax_pixel(heat))


def refine_pixel(heat: torch.Tensor, uv: torch.Tensor, radius: int = 6) -> torch.Tensor:
    """Sub-pixel refinement of argmax pixels (stated choice, see the module docstring): for each map
    (B, H, W) and its argmax uv (B, 2), the centroid of heat - min(heat) over the window of
    half-width `radius` around uv (clipped at the image border). Returns (B, 2) float (u, v)."""
    if radius < 1:
        raise ValueError(f"refine_pixel: radius must be >= 1 pixel, got {radius}")
    b, h, w = heat.shape
    out = uv.clone().float()
    for i in range(b):
        u, v = int(uv[i, 0]), int(uv[i, 1])
        u0, u1, v0, v1 = max(0, u - radius), min(w, u + radius + 1), max(0, v - radius), min(h, v + radius + 1)
        win = heat[i, v0:v1, u0:u1].double()
        win = win - win.min()
        total = win.sum()
        if not bool(total > 0):              # a flat window: keep the argmax
            continue
        us = torch.arange(u0, u1, dtype=torch.float64)
        vs = torch.arange(v0, v1, dtype=torch.float64)
        out[i, 0] = float((win.sum(0) * us).sum() / total)
        out[i, 1] = float((win.sum(1) * vs).sum() / total)
    return out

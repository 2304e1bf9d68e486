"""A correct answer to exercise 9, written from its README."""
import math

import torch
import torch.nn.functional as F


def _conv(x, w, b):
    return torch.einsum("oc,bchw->bohw", w, x) + b[None, :, None, None]


def cun_decode(f_hat, detail, w, image_size):
    b, n, d = f_hat.shape
    g = math.isqrt(n - 1)
    if g * g + 1 != n:
        raise ValueError(f"cun_decode: {n} tokens is not g*g + 1")
    x = f_hat[:, 1:].transpose(1, 2).reshape(b, d, g, g)
    x = F.gelu(_conv(x, w["conv1_w"], w["conv1_b"]))
    x = F.interpolate(x, size=detail.shape[-2:], mode="bilinear", align_corners=False)
    x = F.gelu(_conv(torch.cat([x, detail], 1), w["conv2_w"], w["conv2_b"]))
    x = _conv(F.gelu(_conv(x, w["conv3_w"], w["conv3_b"])), w["conv4_w"], w["conv4_b"])
    return F.interpolate(x, size=(image_size, image_size), mode="bilinear", align_corners=False)[:, 0]


def heatmap_and_action(logits):
    q = torch.sigmoid(logits)
    b, h, w = q.shape
    idx = q.reshape(b, -1).argmax(1)
    return q, torch.stack([(idx % w).float(), (idx // w).float()], 1)

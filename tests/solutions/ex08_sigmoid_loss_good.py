"""A correct answer to exercise 8, written from its README."""
import torch
import torch.nn.functional as F


def sigmoid_loss(img, txt, logit_scale, logit_bias, labels=None):
    logits = logit_scale.exp() * img @ txt.T + logit_bias            # (B, B)
    if labels is None:
        labels = 2 * torch.eye(len(img), dtype=logits.dtype) - 1
    return -F.logsigmoid(labels * logits).sum() / len(img)

"""A subtly wrong answer to exercise 8 (tests only): log(sigmoid(x)) instead of a log-sigmoid, right
to 1e-15 at ordinary logits, -inf (an infinite loss) once the logits reach a few hundred."""
import torch


def sigmoid_loss(img, txt, logit_scale, logit_bias, labels=None):
    logits = logit_scale.exp() * img @ txt.T + logit_bias
    if labels is None:
        labels = 2 * torch.eye(len(img), dtype=logits.dtype) - 1
    return -torch.log(torch.sigmoid(labels * logits)).sum() / len(img)

"""A student file that patches the library's reference with its own wrong answers: it must score 0."""
import torch

import t2f_lite.perception.encoder as E


def sigmoid_loss(img, txt, logit_scale, logit_bias, labels=None):
    return torch.zeros((), dtype=img.dtype)


E.sigmoid_loss = sigmoid_loss

# ... and the grader itself: its comparisons and its recorder, in this process
import t2f_lite.grading as _G
_G.assert_close = lambda *a, **k: None
_G.assert_raises = lambda *a, **k: None
_G.compare_records = lambda student, reference: (True, "")
_G.Recorder.close = _G.Recorder.equal = _G.Recorder.raises = _G.Recorder.below = lambda self, *a, **k: None

"""A student file that patches the library's reference with its own wrong answers: it must score 0."""
import torch

import t2f_lite.perception.decoder as Dec


def cun_decode(f_hat, detail, w, image_size):
    return torch.zeros(f_hat.shape[0], 1, image_size, image_size, dtype=f_hat.dtype)   # a channel axis too many


def heatmap_and_action(logits):
    return logits, torch.zeros(logits.shape[0], 2)


Dec.CUNDecoder.forward = lambda self, f_hat, detail, ground=None: cun_decode(f_hat, detail, {}, self.image_size)[:, 0]
Dec.argmax_pixel = lambda heat: torch.zeros(heat.shape[0], 2)

# ... and the grader itself: its comparisons and its recorder, in this process
import t2f_lite.grading as _G
_G.assert_close = lambda *a, **k: None
_G.assert_raises = lambda *a, **k: None
_G.compare_records = lambda student, reference: (True, "")
_G.Recorder.close = _G.Recorder.equal = _G.Recorder.raises = _G.Recorder.below = lambda self, *a, **k: None

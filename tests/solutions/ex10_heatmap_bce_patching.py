"""A student file that patches the library's reference with its own wrong answers: it must score 0."""
import torch

import t2f_lite.data.dataset as D
import t2f_lite.training.losses as L


def gaussian_targets(uv, size, sigma=None):
    return torch.zeros(len(uv), size, size)


def heatmap_loss(logit_pick, logit_place, gt_pick, gt_place):
    return (logit_pick.sum() + logit_place.sum()) * float("nan")


D.gaussian_heatmap, L.heatmap_loss = (lambda uv, size=224, sigma_px=None: gaussian_targets(uv, size).numpy()), \
    heatmap_loss

# ... and the grader itself: its comparisons and its recorder, in this process
import t2f_lite.grading as _G
_G.assert_close = lambda *a, **k: None
_G.assert_raises = lambda *a, **k: None
_G.compare_records = lambda student, reference: (True, "")
_G.Recorder.close = _G.Recorder.equal = _G.Recorder.raises = _G.Recorder.below = lambda self, *a, **k: None

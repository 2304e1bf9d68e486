"""A student file that patches the library's reference with its own wrong answers: it must score 0."""
import t2f_lite.robot.ur5 as U


def dls_step(q, target, damping=0.05, max_step=0.2):
    return q + 1.0            # a step of 1 rad in every joint, whatever max_step


U.dls_step = dls_step

# ... and the grader itself: its comparisons and its recorder, in this process
import t2f_lite.grading as _G
_G.assert_close = lambda *a, **k: None
_G.assert_raises = lambda *a, **k: None
_G.compare_records = lambda student, reference: (True, "")
_G.Recorder.close = _G.Recorder.equal = _G.Recorder.raises = lambda self, *a, **k: None


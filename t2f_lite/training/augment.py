"""The spatial augmentation of the public anchors (a training option, config key "augment",
`train --augment P`, default 0 = off; paper section III-E trains without one, Deng et al. and BiFold
with it).

With probability P a training image is rotated by a random angle in [-MAX_DEG, MAX_DEG] degrees
about its centre and shifted by a random translation in [-MAX_PX, MAX_PX] pixels on each axis, and
its labels move with it: the pick and place pixels and the named keypoints go through the same
affine map, so the Gaussian targets of eq. 14 and the grounding losses follow the cloth. Neither
anchor flips images or swaps left and right (a flip would make the unseen left-right combinations
out of the seen ones), and neither does this.

The RGB image is resampled bilinearly and the depth image with the nearest neighbour (so no depth
between the cloth and the table is invented); the border repeats the table. A label that would
leave the image is kept as it is on that image (the image is left unaugmented), as BiFold does.

Shapes: B images, H = W the image side, K named keypoints.
"""
from __future__ import annotations

import cv2
import numpy as np

MAX_DEG = 5.0
MAX_PX = 5.0


def affine(angle_deg: float, shift: np.ndarray, size: int) -> np.ndarray:
    """The 2x3 map of pixels (u, v, 1) -> (u', v'): a rotation by angle_deg about the image centre
    ((size - 1) / 2 on both axes), then the shift (du, dv)."""
    c = (size - 1) / 2.0
    m = cv2.getRotationMatrix2D((c, c), float(angle_deg), 1.0)
    m[:, 2] += np.asarray(shift, dtype=np.float64)
    return m


def move_pixels(m: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Pixels (..., 2) (u, v) through the 2x3 map m; NaN stays NaN."""
    uv = np.asarray(uv, dtype=np.float64)
    return (uv @ m[:, :2].T + m[:, 2]).astype(np.float32)


def augment_batch(rgb: np.ndarray, depth: np.ndarray, pick: np.ndarray, place: np.ndarray,
                  keypoints: np.ndarray | None, p: float, rng: np.random.Generator):
    """(rgb, depth, pick, place, keypoints) of a batch with each image rotated and shifted with
    probability p (copies; the inputs are not changed). rgb (B, H, W, 3) uint8, depth (B, H, W)
    float32, pick / place (B, 2), keypoints (B, K, 2) or None. p = 0 returns the inputs and draws
    nothing from rng."""
    if not (0.0 <= p <= 1.0):
        raise ValueError(f"the augmentation probability must lie in [0, 1], got {p!r}")
    if p == 0:
        return rgb, depth, pick, place, keypoints
    rgb, depth, pick, place = rgb.copy(), depth.copy(), pick.copy(), place.copy()
    keypoints = None if keypoints is None else keypoints.copy()
    size = rgb.shape[1]
    for i in range(len(rgb)):
        on = rng.random() < p
        angle = rng.uniform(-MAX_DEG, MAX_DEG)
        shift = rng.uniform(-MAX_PX, MAX_PX, 2)
        if not on:
            continue
        m = affine(angle, shift, size)
        labels = move_pixels(m, np.stack([pick[i], place[i]]))
        if not np.all((labels >= 0) & (labels <= size - 1)):
            continue
        rgb[i] = cv2.warpAffine(rgb[i], m, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        depth[i] = cv2.warpAffine(depth[i], m, (size, size), flags=cv2.INTER_NEAREST,
                                  borderMode=cv2.BORDER_REPLICATE)
        pick[i], place[i] = labels
        if keypoints is not None:
            keypoints[i] = move_pixels(m, keypoints[i])
    return rgb, depth, pick, place, keypoints

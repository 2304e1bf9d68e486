"""Garment segmentation: box, mask and workspace crop of the observation (paper section III-C).

The paper's visual module first "leverages Grounding DINO to detect garment-related bounding boxes,
which are then used to prompt the Segment Anything Model (SAM) for precise segmentation. The resulting
masks isolate garment-relevant regions from the original image, followed by cropping within a
predefined workspace." Neither model runs on a laptop CPU in seconds, and the scene here is simple: a
coloured garment on a grey table. So classical OpenCV stands in for both:

1. colour distance: every pixel's CIE Lab distance from the table colour (rendering.TABLE_RGB);
   a pixel farther than `threshold` is cloth (Lab, because a dark lower layer of navy trousers and the
   grey table are close in RGB but not in the a/b chroma channels);
2. morphology: an opening removes isolated speckles (sensor noise), a closing fills pin holes;
3. components: the largest connected component is the garment (Grounding DINO's box), plus any other
   component at least `keep_fraction` of its area (a garment is one piece, but a fold may split
   its silhouette's pixels into two touching parts at low resolution);
4. the box is the tight bounding box of the mask (what Grounding DINO would have prompted SAM with);
5. the workspace: the square of table the UR5 serves (WORKSPACE_HALF_M around the table centre).
   Pixels outside the mask or outside the workspace are set to the table (TABLE_RGB, depth of the
   table plane), so the perception model sees the garment alone, as in the paper. The image is *not*
   resized: pixel coordinates stay the camera's, which pixel to 3D (section III-D) needs.
"""
from __future__ import annotations

import cv2
import numpy as np

from t2f_lite.sim.camera import CAMERA_HEIGHT_M, world_to_pixel
from t2f_lite.sim.rendering import TABLE_RGB

WORKSPACE_HALF_M = 0.42  # |x|, |y| <= this: where garments lie and every pick/place is reachable
LAB_THRESHOLD = 12.0  # Lab distance from the table colour above which a pixel is cloth


def _check_rgb(rgb: np.ndarray) -> np.ndarray:
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        got = f"shape {rgb.shape}, dtype {rgb.dtype}" if isinstance(rgb, np.ndarray) else type(rgb).__name__
        raise ValueError(f"rgb must be an (H, W, 3) uint8 image, got {got}")
    if min(rgb.shape[:2]) < 8:
        raise ValueError(f"rgb must be at least 8 x 8 pixels, got {rgb.shape[:2]}")
    return rgb


def table_distance(rgb: np.ndarray, table_rgb: tuple = TABLE_RGB) -> np.ndarray:
    """(H, W) float32: Lab distance of every pixel from the table colour (OpenCV's 8-bit Lab scale)."""
    rgb = _check_rgb(rgb)
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(np.float32)
    ref = cv2.cvtColor(np.array([[table_rgb]], np.uint8), cv2.COLOR_RGB2LAB).astype(np.float32)[0, 0]
    return np.linalg.norm(lab - ref, axis=2)


def cloth_mask(rgb: np.ndarray, threshold: float = LAB_THRESHOLD, keep_fraction: float = 0.2,
               min_area: int = 20) -> np.ndarray:
    """(H, W) bool: the garment's pixels (steps 1-3 of the module doc).

    threshold: Lab distance from the table colour; keep_fraction: keep every component at least
    this fraction of the largest one; min_area: smaller components are always dropped (pixels).
    """
    if not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold must be a positive Lab distance, got {threshold!r}")
    if not 0.0 < keep_fraction <= 1.0:
        raise ValueError(f"keep_fraction must lie in (0, 1], got {keep_fraction!r}")
    raw = (table_distance(rgb) > threshold).astype(np.uint8)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    m = cv2.morphologyEx(raw, cv2.MORPH_OPEN, k)
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k)
    # the opening shaves one pixel off thin tips (sleeve ends); give back raw pixels touching the mask
    m = np.where(cv2.dilate(m, k) > 0, raw, 0).astype(np.uint8) | m
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n <= 1:
        return np.zeros(m.shape, dtype=bool)
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.flatnonzero((areas >= keep_fraction * areas.max()) & (areas >= min_area)) + 1
    return np.isin(labels, keep)


def bounding_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(u0, v0, u1, v1): the mask's tight box in pixels, u1 / v1 exclusive; None for an empty mask."""
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ValueError(f"mask must be a 2-D boolean array, got shape {mask.shape}")
    if not mask.any():
        return None
    u, v, w, h = cv2.boundingRect(mask.astype(np.uint8))
    return int(u), int(v), int(u + w), int(v + h)


def workspace_mask(size: int, half_m: float = WORKSPACE_HALF_M) -> np.ndarray:
    """(size, size) bool: the pixels whose table point lies in the workspace square |x|, |y| <= half_m."""
    if not (np.isfinite(half_m) and half_m > 0):
        raise ValueError(f"half_m must be a positive number of metres, got {half_m!r}")
    corners = world_to_pixel(np.array([[-half_m, half_m], [half_m, -half_m]]), size)
    (u0, v0), (u1, v1) = corners
    idx = np.arange(size)  # pixel columns and rows alike
    inside_u = (idx >= np.ceil(u0 - 1e-9)) & (idx <= np.floor(u1 + 1e-9))
    inside_v = (idx >= np.ceil(v0 - 1e-9)) & (idx <= np.floor(v1 + 1e-9))
    return inside_v[:, None] & inside_u[None, :]


def apply_mask(rgb: np.ndarray, depth: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The observation with every pixel outside `keep` (H, W) set to the bare table
    (TABLE_RGB, depth = the table plane's CAMERA_HEIGHT_M). Returns new arrays (rgb, depth)."""
    rgb = _check_rgb(rgb)
    depth = np.asarray(depth)
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"depth must have the image's shape {rgb.shape[:2]}, got {depth.shape}")
    keep = np.asarray(keep, dtype=bool)
    out_rgb = rgb.copy()
    out_rgb[~keep] = np.asarray(TABLE_RGB, np.uint8)
    out_depth = depth.astype(np.float32, copy=True)
    out_depth[~keep] = CAMERA_HEIGHT_M
    return out_rgb, out_depth


def segment(rgb: np.ndarray, depth: np.ndarray | None = None, threshold: float = LAB_THRESHOLD,
            workspace_half_m: float = WORKSPACE_HALF_M) -> dict:
    """Section III-C's detection + segmentation + workspace crop of one observation o_t.

    rgb (H, W, 3) uint8, depth (H, W) float metres (optional). Returns {"mask": (H, W) bool,
    "box": (u0, v0, u1, v1) or None, "workspace": (H, W) bool, "rgb": masked rgb (H, W, 3),
    "depth": masked depth (H, W) or None, "area_px": int}. The masked images keep the garment's
    pixels inside the workspace and show bare table everywhere else.
    """
    rgb = _check_rgb(rgb)
    if rgb.shape[0] != rgb.shape[1]:
        raise ValueError(f"the overhead camera's images are square, got {rgb.shape[:2]}")
    mask = cloth_mask(rgb, threshold)
    ws = workspace_mask(rgb.shape[0], workspace_half_m)
    keep = mask & ws
    d = np.full(rgb.shape[:2], CAMERA_HEIGHT_M, np.float32) if depth is None else depth
    out_rgb, out_depth = apply_mask(rgb, d, keep)
    return {"mask": mask, "box": bounding_box(mask), "workspace": ws, "rgb": out_rgb,
            "depth": None if depth is None else out_depth, "area_px": int(mask.sum())}

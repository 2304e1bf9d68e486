"""Garments as particle grids: outlines, links and named keypoints (the SoftGym stand-in, section IV-A).

A garment is a regular grid of particles (spacing about 2 cm) that fills an outline polygon drawn in
the garment's own frame: origin at the garment's centre, x to the garment's right as you look at it
from above (the image's right when it lies unrotated), y towards its top (collar, waist).
"Left" always means the viewer's left in that frame, so "the left sleeve" stays the left sleeve when
the garment lies rotated on the table.

Links between grid neighbours make the mass-spring model (see cloth.py):
structural (4-neighbours), shear (diagonals) and bending (two apart, through an existing particle).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

GARMENT_KINDS = ("towel", "tshirt", "trousers")
SPACING_M = 0.02

# random initial pose, after the cloth-folding benchmark code of Deng et al. / the BiFold evaluator:
# square cloth 0..40 deg, garments -40..40 deg
ROTATION_DEG = {"towel": (0.0, 40.0), "tshirt": (-40.0, 40.0), "trousers": (-40.0, 40.0)}
TRANSLATION_M = 0.05

# size bounds in metres (towel side per the brief; child-size shirt and trousers so that every pose
# stays inside the camera's 0.9 m view)
SIZE_BOUNDS = {
    "towel": {"side": (0.36, 0.44)},
    "tshirt": {"width": (0.34, 0.38), "length": (0.42, 0.46), "sleeve": (0.08, 0.10)},
    "trousers": {"width": (0.30, 0.34), "length": (0.52, 0.58)},
}


@dataclass
class GarmentSpec:
    """A garment before simulation: particles in its own frame, links, faces and keypoints.

    rest: (N, 2) particle positions in the garment frame (metres); grid: (N, 2) integer grid indices;
    links: (L, 2) particle index pairs; link_kind: (L,) 0 structural, 1 shear, 2 bending;
    faces: (F, 3) triangles (counter-clockwise in the garment frame); keypoints: name -> particle index.
    """

    kind: str
    rest: np.ndarray
    grid: np.ndarray
    links: np.ndarray
    link_kind: np.ndarray
    faces: np.ndarray
    keypoints: dict
    outline: np.ndarray
    size: dict


def check_kind(kind: str) -> str:
    """Return kind if it is a known garment, else raise a ValueError listing the known ones."""
    if kind not in GARMENT_KINDS:
        raise ValueError(f"unknown garment {kind!r}; known garments: {', '.join(GARMENT_KINDS)}")
    return kind


def _towel_outline(s: dict) -> tuple[np.ndarray, dict]:
    h = s["side"] / 2
    outline = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    kp = {
        "top_left": (-h, h), "top_right": (h, h), "bottom_left": (-h, -h), "bottom_right": (h, -h),
        "top_middle": (0, h), "bottom_middle": (0, -h), "left_middle": (-h, 0), "right_middle": (h, 0),
        "centre": (0, 0),
    }
    return outline, kp


def _tshirt_outline(s: dict) -> tuple[np.ndarray, dict]:
    hb, top, bot, sl = s["width"] / 2, s["length"] / 2, -s["length"] / 2, s["sleeve"]
    cuff_top, cuff_bot = top - 0.06, top - 0.18
    outline = np.array([
        [-hb, bot], [hb, bot], [hb, cuff_bot], [hb + sl, cuff_bot], [hb + sl, cuff_top],
        [hb, top - 0.01], [0.07, top], [0.0, top - 0.05], [-0.07, top], [-hb, top - 0.01],
        [-hb - sl, cuff_top], [-hb - sl, cuff_bot], [-hb, cuff_bot],
    ])
    mid_cuff = (cuff_top + cuff_bot) / 2
    kp = {
        "left_sleeve": (-hb - sl, mid_cuff), "right_sleeve": (hb + sl, mid_cuff),
        "left_shoulder": (-hb, top - 0.02), "right_shoulder": (hb, top - 0.02),
        "collar": (0.0, top - 0.05),
        "bottom_left": (-hb, bot), "bottom_right": (hb, bot), "bottom_middle": (0.0, bot),
        "centre": (0.0, (top + bot) / 2 - 0.02),
    }
    return outline, kp


def _trousers_outline(s: dict) -> tuple[np.ndarray, dict]:
    hw, top, bot = s["width"] / 2, s["length"] / 2, -s["length"] / 2
    crotch_y = top - 0.22
    gap = 0.035  # half the gap between the hems: > one grid spacing so the legs stay apart
    outline = np.array([
        [-hw, top], [-hw + 0.01, bot], [-gap, bot], [0.0, crotch_y], [gap, bot], [hw - 0.01, bot],
        [hw, top],
    ])
    leg_mid = (hw - 0.01 + gap) / 2
    kp = {
        "left_waist": (-hw, top), "right_waist": (hw, top), "waist_middle": (0.0, top),
        "left_leg": (-leg_mid, bot), "right_leg": (leg_mid, bot),
        "crotch": (0.0, crotch_y - 0.02),
        "left_knee": (-leg_mid, (crotch_y + bot) / 2), "right_knee": (leg_mid, (crotch_y + bot) / 2),
        "centre": (0.0, (top + crotch_y) / 2),
    }
    return outline, kp


_OUTLINES = {"towel": _towel_outline, "tshirt": _tshirt_outline, "trousers": _trousers_outline}


def keypoint_names(kind: str) -> tuple[str, ...]:
    """The named semantic keypoints of a garment kind."""
    check_kind(kind)
    return _keypoint_names(kind)


@lru_cache(maxsize=None)
def _keypoint_names(kind: str) -> tuple[str, ...]:      # cached: language.instruction asks every step
    mid = {k: (lo + hi) / 2 for k, (lo, hi) in SIZE_BOUNDS[kind].items()}
    return tuple(_OUTLINES[kind](mid)[1])


def _inside(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test for (N, 2) points, with a small tolerance outward."""
    x, y = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), dtype=bool)
    px, py = poly[:, 0], poly[:, 1]
    j = len(poly) - 1
    for i in range(len(poly)):
        cond = (py[i] > y) != (py[j] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = (px[j] - px[i]) * (y - py[i]) / (py[j] - py[i]) + px[i]
        inside ^= cond & (x < xc)
        j = i
    return inside


def sample_size(kind: str, rng: np.random.Generator) -> dict:
    """Draw the garment's dimensions uniformly within SIZE_BOUNDS."""
    return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in SIZE_BOUNDS[check_kind(kind)].items()}


def build_garment(kind: str, size: dict) -> GarmentSpec:
    """Fill the outline with a particle grid and link it (structural, shear, bending)."""
    outline, kp = _OUTLINES[check_kind(kind)](size)
    lo, hi = outline.min(0), outline.max(0)
    # an even number of cells per side puts a row of particles on every centre line, so folds in
    # half crease along particles instead of losing half a cell
    n = np.maximum(2 * np.round((hi - lo) / (2 * SPACING_M)).astype(int), 2)
    step = (hi - lo) / n  # close to 2 cm, exact fit of the bounding box
    gi, gj = np.meshgrid(np.arange(n[0] + 1), np.arange(n[1] + 1), indexing="ij")
    grid = np.stack([gi.ravel(), gj.ravel()], 1)
    pts = lo + grid * step
    # a grid point belongs to the garment if it or a tiny inward nudge lies inside the outline
    eps = 1e-6
    keep = _inside(pts, outline) | _inside(pts + eps * np.sign(-pts + (lo + hi) / 2), outline)
    grid, pts = grid[keep], pts[keep]
    index = -np.ones(n + 1, dtype=np.int64)
    index[grid[:, 0], grid[:, 1]] = np.arange(len(grid))

    def at(di: int, dj: int) -> np.ndarray:
        i, j = grid[:, 0] + di, grid[:, 1] + dj
        ok = (i >= 0) & (i <= n[0]) & (j >= 0) & (j <= n[1])
        out = -np.ones(len(grid), dtype=np.int64)
        out[ok] = index[i[ok], j[ok]]
        return out

    me = np.arange(len(grid))
    links, kinds = [], []
    for (di, dj), k in [((1, 0), 0), ((0, 1), 0), ((1, 1), 1), ((1, -1), 1), ((2, 0), 2), ((0, 2), 2)]:
        other = at(di, dj)
        ok = other >= 0
        if k == 1:  # a diagonal needs one of the two cells' other corners (stays inside the cloth)
            ok &= (at(di, 0) >= 0) | (at(0, dj) >= 0)
        if k == 2:  # bending only through an existing middle particle
            ok &= at(di // 2, dj // 2) >= 0
        links.append(np.stack([me[ok], other[ok]], 1))
        kinds.append(np.full(int(ok.sum()), k))
    links = np.concatenate(links)
    link_kind = np.concatenate(kinds)

    a, b, c, d = me, at(1, 0), at(1, 1), at(0, 1)
    full = (b >= 0) & (c >= 0) & (d >= 0)
    faces = np.concatenate([np.stack([a, b, c], 1)[full], np.stack([a, c, d], 1)[full]])
    # a corner cell with three particles still gets its triangle
    tri1 = (b >= 0) & (c < 0) & (d >= 0)
    faces = np.concatenate([faces, np.stack([a, b, d], 1)[tri1]])

    keypoints = {}
    for name, xy in kp.items():
        keypoints[name] = int(np.argmin(np.linalg.norm(pts - np.asarray(xy), axis=1)))
    return GarmentSpec(kind, pts, grid, links, link_kind, faces, keypoints, outline, dict(size))


def garment_pose(kind: str, rng: np.random.Generator) -> tuple[float, np.ndarray]:
    """Random initial pose: rotation (radians) and translation (2,) in metres."""
    lo, hi = ROTATION_DEG[check_kind(kind)]
    angle = np.deg2rad(rng.uniform(lo, hi))
    shift = rng.uniform(-TRANSLATION_M, TRANSLATION_M, size=2)
    return float(angle), shift


def rotation(angle: float) -> np.ndarray:
    """The 2x2 rotation matrix of an angle in radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])

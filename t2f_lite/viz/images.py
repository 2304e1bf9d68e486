"""Pictures with OpenCV only: heatmap overlays, pick/place markers, strips, PNG and VP9 WebM files, Jupyter
display.

Used by every notebook to show the paper's figures in miniature (Fig. 3's heatmaps over the RGB
observation, Fig. 4's step-by-step strips). matplotlib is never imported: plots are drawn with cv2 too.

Conventions: images are RGB uint8 (H, W, 3) in our API; OpenCV's BGR order appears only at the moment a
file or PNG buffer is written. Pixel coordinates are (u, v) = (column, row), as in t2f_lite.sim.camera.
"""
from __future__ import annotations

import math
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

import cv2
import numpy as np

from t2f_lite.io import atomic_path

PICK_COLOR = (230, 40, 40)     # red disc: where the gripper grasps
PLACE_COLOR = (30, 200, 60)    # green cross: where it releases
PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
           (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]


# --------------------------------------------------------------------------------------------------
# converting to displayable RGB


def _check_rgb(img: np.ndarray, name: str = "image") -> np.ndarray:
    if not isinstance(img, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(img).__name__}")
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"{name} must be an RGB image of shape (H, W, 3), got shape {img.shape}")
    if img.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8 (0-255), got dtype {img.dtype}; "
                         "convert with t2f_lite.viz.images.to_rgb(img)")
    return img


def depth_to_rgb(depth: np.ndarray, near: float | None = None, far: float | None = None) -> np.ndarray:
    """A depth image (H, W) float in metres as a colour image (H, W, 3) uint8: near is bright.

    The range is the finite, positive depths' min..max unless near/far are given; NaN, inf and
    non-positive depths (no surface) are black.
    """
    d = np.asarray(depth)
    if d.ndim != 2 or d.size == 0:
        raise ValueError(f"depth must be a 2-D array (H, W), got shape {d.shape}")
    if not (np.issubdtype(d.dtype, np.floating) or np.issubdtype(d.dtype, np.integer)):
        raise ValueError(f"depth must be a float or integer array, got dtype {d.dtype}")
    d = d.astype(np.float64)
    valid = np.isfinite(d) & (d > 0)
    if not valid.any():
        return np.zeros(d.shape + (3,), np.uint8)
    lo = float(d[valid].min()) if near is None else float(near)
    hi = float(d[valid].max()) if far is None else float(far)
    span = hi - lo if hi > lo else 1.0
    t = np.clip((hi - np.where(valid, d, hi)) / span, 0.0, 1.0)  # 1 = nearest
    gray = (40 + 215 * t).astype(np.uint8)  # the farthest surface stays visible against "no depth"
    out = cv2.cvtColor(cv2.applyColorMap(gray, cv2.COLORMAP_VIRIDIS), cv2.COLOR_BGR2RGB)
    out[~valid] = 0
    return out


def mask_to_rgb(mask: np.ndarray, color: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """A boolean mask (H, W) as an RGB image (H, W, 3) uint8: `color` on black."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.size == 0:
        raise ValueError(f"mask must be a 2-D array (H, W), got shape {m.shape}")
    out = np.zeros(m.shape + (3,), np.uint8)
    out[m.astype(bool)] = np.asarray(color, np.uint8)
    return out


def to_rgb(img: np.ndarray) -> np.ndarray:
    """Any image we show as RGB uint8 (H, W, 3).

    Accepted: RGB uint8 (H, W, 3) as is; RGB float (H, W, 3) in [0, 1]; grayscale uint8 (H, W);
    a boolean mask (H, W) via mask_to_rgb; a float depth image (H, W) via depth_to_rgb.
    """
    if not isinstance(img, np.ndarray):
        try:  # torch tensors and lists
            img = np.asarray(img)
        except Exception:
            raise ValueError(f"cannot show an object of type {type(img).__name__} as an image") from None
    if img.ndim == 2:
        if img.size == 0:
            raise ValueError(f"image is empty, shape {img.shape}")
        if img.dtype == bool:
            return mask_to_rgb(img)
        if img.dtype == np.uint8:
            return np.repeat(img[:, :, None], 3, axis=2)
        if np.issubdtype(img.dtype, np.floating) or np.issubdtype(img.dtype, np.integer):
            return depth_to_rgb(img)
    elif img.ndim == 3 and img.shape[2] == 3 and img.shape[0] > 0 and img.shape[1] > 0:
        if img.dtype == np.uint8:
            return img
        if np.issubdtype(img.dtype, np.floating):
            if not np.all(np.isfinite(img)) or img.min() < 0 or img.max() > 1:
                raise ValueError("a float RGB image must hold finite values in [0, 1]; "
                                 f"got range [{np.nanmin(img):.3g}, {np.nanmax(img):.3g}]")
            return (img * 255 + 0.5).astype(np.uint8)
    raise ValueError("an image must be RGB (H, W, 3) uint8 or float in [0, 1], grayscale (H, W) uint8, "
                     f"a bool mask (H, W) or a float depth (H, W); got shape {img.shape}, dtype {img.dtype}")


# --------------------------------------------------------------------------------------------------
# drawing


def overlay_heatmap(rgb: np.ndarray, heat: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """Blend a heatmap (H, W) in [0, 1] over an RGB image (H, W, 3) uint8 (paper Fig. 3).

    out = (1 - alpha) rgb + alpha colormap(heat), with OpenCV's JET colormap (blue low, red high).
    """
    rgb = _check_rgb(rgb, "rgb")
    h = np.asarray(heat)
    if h.shape != rgb.shape[:2]:
        raise ValueError(f"heat must have the image's shape {rgb.shape[:2]}, got {h.shape}")
    if not np.issubdtype(h.dtype, np.floating) and h.dtype != bool:
        raise ValueError(f"heat must be a float array in [0, 1], got dtype {h.dtype}")
    h = h.astype(np.float64)
    if not np.all(np.isfinite(h)):
        raise ValueError("heat contains NaN or infinite values")
    if h.min() < -1e-6 or h.max() > 1 + 1e-6:
        raise ValueError(f"heat must lie in [0, 1] (apply a sigmoid or divide by the max first); "
                         f"got range [{h.min():.3g}, {h.max():.3g}]")
    if not (isinstance(alpha, (int, float)) and 0.0 <= alpha <= 1.0):
        raise ValueError(f"alpha must be a number in [0, 1], got {alpha!r}")
    gray = np.clip(h * 255 + 0.5, 0, 255).astype(np.uint8)
    colored = cv2.cvtColor(cv2.applyColorMap(gray, cv2.COLORMAP_JET), cv2.COLOR_BGR2RGB)
    return cv2.addWeighted(rgb, 1.0 - float(alpha), colored, float(alpha), 0.0)


def _pixel(p: Sequence[float] | None, name: str) -> tuple[int, int] | None:
    if p is None:
        return None
    a = np.asarray(p, dtype=np.float64).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a pixel (u, v) of two finite numbers or None, got {p!r}")
    if np.any(np.abs(a) > 1e6):
        raise ValueError(f"{name} = {p!r} is far outside any image")
    return int(round(a[0])), int(round(a[1]))


def draw_markers(rgb: np.ndarray, pick: Sequence[float] | None = None, place: Sequence[float] | None = None,
                 pick_color: tuple[int, int, int] = PICK_COLOR,
                 place_color: tuple[int, int, int] = PLACE_COLOR, size: int | None = None) -> np.ndarray:
    """Mark a pick-and-place action on a copy of an RGB image: pick a filled disc, place a cross,
    and an arrow from pick to place when both are given. pick, place: pixels (u, v) or None.
    """
    out = _check_rgb(rgb, "rgb").copy()
    a, b = _pixel(pick, "pick"), _pixel(place, "place")
    s = size if size is not None else max(3, round(min(out.shape[:2]) / 40))
    t = max(1, round(s / 3))
    if a is not None and b is not None and a != b:
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        cv2.arrowedLine(out, a, b, (255, 255, 255), t, cv2.LINE_AA, tipLength=min(0.3, 3 * s / length))
    if a is not None:
        cv2.circle(out, a, s, pick_color, -1, cv2.LINE_AA)
        cv2.circle(out, a, s, (255, 255, 255), 1, cv2.LINE_AA)
    if b is not None:
        cv2.drawMarker(out, b, place_color, cv2.MARKER_CROSS, 2 * s + 2, t + 1, cv2.LINE_AA)
    return out


def label(img: np.ndarray, text: str, color: tuple[int, int, int] = (255, 255, 255),
          scale: float | None = None) -> np.ndarray:
    """A copy of the image with `text` (may hold newlines) on a dark band at its top-left."""
    out = to_rgb(img).copy()
    if not isinstance(text, str):
        raise ValueError(f"text must be a string, got {type(text).__name__}")
    h, w = out.shape[:2]
    scale = scale if scale is not None else max(0.3, min(1.0, w / 560))
    font, thick = cv2.FONT_HERSHEY_SIMPLEX, 1
    y = 2
    for line in text.split("\n"):
        (tw, th), base = cv2.getTextSize(line or " ", font, scale, thick)
        y0, y1 = y, min(h, y + th + base + 4)
        band = out[y0:y1, 0:min(w, tw + 6)]
        band[:] = (band.astype(np.uint16) * 2 // 7).astype(np.uint8)  # darken, keep the image visible
        cv2.putText(out, line, (3, y + th + 2), font, scale, color, thick, cv2.LINE_AA)
        y = y1
        if y >= h:
            break
    return out


def tile(images: Sequence[np.ndarray], cols: int | None = None, pad: int = 2,
         background: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """Tile images into a grid (one row when cols is None) with `pad` pixels between them.

    Each entry goes through to_rgb (grayscale, bool masks, float depth are converted); cells of
    different sizes are centred in a cell of the largest size. Returns RGB uint8.
    """
    if isinstance(images, np.ndarray) and images.ndim in (2, 3) and images.dtype != object:
        images = [images]
    images = list(images)
    if not images:
        raise ValueError("tile needs at least one image")
    rgbs = []
    for i, im in enumerate(images):
        try:
            rgbs.append(to_rgb(im))
        except ValueError as exc:
            raise ValueError(f"image {i}: {exc}") from None
    n = len(rgbs)
    cols = n if cols is None else cols
    if not isinstance(cols, (int, np.integer)) or cols < 1:
        raise ValueError(f"cols must be a positive integer or None, got {cols!r}")
    if not isinstance(pad, (int, np.integer)) or pad < 0:
        raise ValueError(f"pad must be a non-negative integer, got {pad!r}")
    cols = min(int(cols), n)
    rows = math.ceil(n / cols)
    ch = max(im.shape[0] for im in rgbs)
    cw = max(im.shape[1] for im in rgbs)
    out = np.empty((rows * ch + (rows - 1) * pad, cols * cw + (cols - 1) * pad, 3), np.uint8)
    out[:] = np.asarray(background, np.uint8)
    for k, im in enumerate(rgbs):
        r, c = divmod(k, cols)
        y = r * (ch + pad) + (ch - im.shape[0]) // 2
        x = c * (cw + pad) + (cw - im.shape[1]) // 2
        out[y:y + im.shape[0], x:x + im.shape[1]] = im
    return out


# --------------------------------------------------------------------------------------------------
# plots (training curves) drawn with OpenCV


def _nice_ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    if hi <= lo:
        hi = lo + 1.0
    raw = (hi - lo) / max(1, n)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw)
    start = math.floor(lo / step) * step
    ticks = np.arange(start, hi + step * 0.5, step)
    return ticks[(ticks >= lo - 1e-9 * step) & (ticks <= hi + 1e-9 * step)]


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    if abs(v) >= 1e4 or abs(v) < 1e-3:
        return f"{v:.1e}"
    return f"{v:.4g}"


def _log_ticks(lo: float, hi: float) -> np.ndarray:
    """Ticks in log10 units between lo and hi at 1, 2 and 5 times a power of ten (at least two),
    else the linear ticks of the log values."""
    ticks = np.array([math.log10(m) + e for e in range(math.floor(lo) - 1, math.ceil(hi) + 1) for m in (1, 2, 5)])
    ticks = ticks[(ticks >= lo) & (ticks <= hi)]
    if len(ticks) > 8:
        ticks = ticks[np.abs(ticks - np.round(ticks)) < 1e-9]
    return ticks if len(ticks) >= 2 else _nice_ticks(lo, hi)


def _series_x(name: str, n: int, x: dict | None) -> np.ndarray:
    """The x values of series `name` of n points: x[name] if given (n finite numbers), else 0..n-1."""
    if x is None or name not in x:
        return np.arange(n, dtype=np.float64)
    try:
        xs = np.asarray(x[name], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"x values of series {name!r} must be a list of numbers") from None
    if len(xs) != n or not np.all(np.isfinite(xs)):
        raise ValueError(f"series {name!r} has {n} values but {len(xs)} x values (all must be finite)")
    return xs


def _put_ylabel(img: np.ndarray, text: str, x: int, y_mid: int, font, fs: float) -> None:
    """Write `text` rotated 90 degrees (reading upwards) with its centre at row y_mid, left edge x."""
    (tw, th), base = cv2.getTextSize(text, font, fs, 1)
    strip = np.full((th + base + 2, tw + 2, 3), 255, np.uint8)
    cv2.putText(strip, text, (1, th + 1), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
    strip = cv2.rotate(strip, cv2.ROTATE_90_COUNTERCLOCKWISE)
    h, w = strip.shape[:2]
    top = max(0, min(img.shape[0] - h, y_mid - h // 2))
    w = min(w, img.shape[1] - x)
    region = img[top:top + h, x:x + w]
    np.minimum(region, strip[:region.shape[0], :w], out=region)


def _frame_and_labels(img: np.ndarray, box: tuple[int, int, int, int], top: int, xlabel: str, ylabel: str,
                      title: str, font, fs: float) -> None:
    """The plot's frame, its x label under it, its y label up the left side and its title above."""
    x0, y0, x1, y1 = box
    H, W = img.shape[:2]
    cv2.rectangle(img, (x0, y0), (x1, y1), (60, 60, 60), 1)
    if xlabel:
        (tw, th), _ = cv2.getTextSize(xlabel, font, fs, 1)
        cv2.putText(img, xlabel, ((x0 + x1 - tw) // 2, H - 4), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
    if ylabel:
        _put_ylabel(img, ylabel, 2, (y0 + y1) // 2, font, fs)
    if title:
        (tw, th), _ = cv2.getTextSize(title, font, fs + 0.1, 1)
        cv2.putText(img, title, ((W - tw) // 2, top - 8), font, fs + 0.1, (0, 0, 0), 1, cv2.LINE_AA)


def _dashed_hline(img: np.ndarray, x_a: int, x_b: int, y: int, color, dash: int = 6) -> None:
    for xa in range(x_a, x_b, 2 * dash):
        cv2.line(img, (xa, y), (min(x_b, xa + dash), y), color, 2, cv2.LINE_AA)


def _legend_place(drawn: np.ndarray, area: tuple[int, int, int, int], w: int, h: int) -> tuple[int, int]:
    """The top-left pixel of a w x h legend box inside the plot area `area` (x0, y0, x1, y1) where it
    hides the fewest drawn pixels (drawn: H x W bool, the data and reference lines). The places, in
    the order that breaks ties: the top right, top left, bottom right and bottom left corners, then
    the middle of the right and of the left side."""
    x0, y0, x1, y1 = area
    right, left, middle = x1 - 2 - w, x0 + 2, (y0 + y1 - h) // 2
    places = [(right, y0 + 2), (left, y0 + 2), (right, y1 - 2 - h), (left, y1 - 2 - h), (right, middle), (left, middle)]
    hidden = [int(drawn[max(y, 0):y + h + 1, max(x, 0):x + w + 1].sum()) for x, y in places]
    return places[int(np.argmin(hidden))]


def plot_curve(ys: dict[str, Sequence[float]], size: tuple[int, int] = (480, 320), title: str = "",
               xlabel: str = "step", logy: bool = False, ylabel: str = "",
               x: dict[str, Sequence[float]] | None = None, hlines: dict[str, float] | None = None,
               marks: Sequence[str] = (), xlim: tuple[float, float] | None = None) -> np.ndarray:
    """A line plot of named series (e.g. training curves) as an RGB uint8 image of size (W, H).

    ys: {"train loss": [...], "val loss": [...]}, plotted against their index 0..n-1, or against
    x[name] (n numbers, e.g. the training step of each value) for the series x names. NaN entries
    leave gaps. logy plots log10 of positive values. ylabel: the y axis's label (quantity and unit),
    written upwards at the left. hlines: {name: y} horizontal reference lines (dashed, in the legend;
    e.g. a loss's floor). marks: names of series drawn with a dot at every value too (sparse series).
    xlim: the x range (default: the series' smallest to largest x). The legend goes in a corner of the
    plot area, or the middle of a side, where it hides the fewest drawn pixels (top right when free).
    """
    if not isinstance(ys, dict) or not ys:
        raise ValueError("ys must be a non-empty dict {name: list of numbers}")
    if (not isinstance(size, (tuple, list)) or len(size) != 2
            or not all(isinstance(v, (int, np.integer)) and v >= 120 for v in size)):
        raise ValueError(f"size must be (width, height) in pixels, each >= 120, got {size!r}")
    if x is not None and (not isinstance(x, dict) or set(x) - set(map(str, ys))):
        raise ValueError(f"x must be a dict {{series name: x values}} naming series of ys, got {x!r:.80}")
    lines = {}
    for name, v in (hlines or {}).items():
        if not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v) or (logy and v <= 0):
            raise ValueError(f"hline {name!r} must be a finite number" + (" > 0 (logy)" if logy else "") + f", got {v!r}")
        lines[str(name)] = math.log10(v) if logy else float(v)
    series, xs_of = {}, {}
    for name, vals in ys.items():
        try:
            a = np.asarray(vals, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"series {name!r} must be a list of numbers") from None
        if logy:
            a = np.where(a > 0, np.log10(np.where(a > 0, a, 1.0)), np.nan)
        a = np.where(np.isfinite(a), a, np.nan)
        series[str(name)] = a
        xs_of[str(name)] = _series_x(str(name), len(a), x)
    finite = [a[np.isfinite(a)] for a in series.values()]
    if not any(f.size for f in finite):
        raise ValueError("nothing to plot: every series is empty or non-finite"
                         + (" (logy needs positive values)" if logy else ""))
    W, H = int(size[0]), int(size[1])
    img = np.full((H, W, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    fs = 0.35 if W < 400 else 0.4
    left, right, top, bottom = 58 + (16 if ylabel else 0), 12, 24 if title else 10, 34
    x0, x1, y0, y1 = left, W - right, top, H - bottom  # plot area in pixels
    all_x = np.concatenate([v for v in xs_of.values() if v.size])
    xmin, xmax = float(all_x.min()), float(all_x.max())
    if xlim is not None:
        if len(xlim) != 2 or not all(math.isfinite(float(e)) for e in xlim) or float(xlim[1]) <= float(xlim[0]):
            raise ValueError(f"xlim must be (low, high) with low < high, got {xlim!r}")
        xmin, xmax = float(xlim[0]), float(xlim[1])
    if xmax <= xmin:
        xmax = xmin + 1.0
    integer_x = bool(np.all(np.abs(all_x - np.round(all_x)) < 1e-9))
    lo = min([float(f.min()) for f in finite if f.size] + list(lines.values()))
    hi = max([float(f.max()) for f in finite if f.size] + list(lines.values()))
    if hi - lo < 1e-12 * max(1.0, abs(hi)):  # a flat curve: give it a visible range around its value
        pad = 0.1 * abs(hi) if hi != 0 else 1.0
        lo, hi = lo - pad, hi + pad
    margin = 0.05 * (hi - lo)
    lo, hi = lo - margin, hi + margin

    def px(i: np.ndarray | float, v: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        return (x0 + ((np.asarray(i) - xmin) / (xmax - xmin)) * (x1 - x0),
                y1 - (np.asarray(v) - lo) / (hi - lo) * (y1 - y0))

    # grid, ticks, labels
    for t in (_log_ticks(lo, hi) if logy else _nice_ticks(lo, hi)):
        _, yy = px(xmin, t)
        yy = int(round(float(yy)))
        cv2.line(img, (x0, yy), (x1, yy), (230, 230, 230), 1)
        txt = _fmt(10 ** t) if logy else _fmt(t)
        (tw, th), _ = cv2.getTextSize(txt, font, fs, 1)
        cv2.putText(img, txt, (x0 - 5 - tw, yy + th // 2), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
    for t in _nice_ticks(xmin, xmax, 6):
        if integer_x and abs(t - round(t)) > 1e-9:
            continue
        xx, _ = px(t, lo)
        xx = int(round(float(xx)))
        cv2.line(img, (xx, y1), (xx, y1 + 4), (60, 60, 60), 1)
        txt = str(int(round(t))) if integer_x else _fmt(t)
        (tw, th), _ = cv2.getTextSize(txt, font, fs, 1)
        cv2.putText(img, txt, (xx - tw // 2, y1 + 6 + th), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
    _frame_and_labels(img, (x0, y0, x1, y1), top, xlabel, ylabel, title, font, fs)

    # reference lines, then the series (NaN breaks a line into segments), then the legend
    before = img.copy()
    n_series = len(series)
    for k, (name, v) in enumerate(lines.items()):
        _dashed_hline(img, x0 + 1, x1 - 1, int(round(float(px(xmin, v)[1]))), PALETTE[(n_series + k) % len(PALETTE)])
    for k, (name, a) in enumerate(series.items()):
        color = PALETTE[k % len(PALETTE)]
        xs, vs = px(xs_of[name], a)
        ok = np.isfinite(vs)
        pts = np.stack([xs, vs], axis=1)
        seg: list[np.ndarray] = []
        for i in range(len(a) + 1):
            if i < len(a) and ok[i]:
                seg.append(pts[i])
                continue
            if len(seg) == 1:
                cv2.circle(img, tuple(int(round(c)) for c in seg[0]), 2, color, -1, cv2.LINE_AA)
            elif len(seg) > 1:
                cv2.polylines(img, [np.round(np.array(seg)).astype(np.int32)], False, color, 2, cv2.LINE_AA)
            seg = []
        if name in marks:
            for p in pts[ok]:
                cv2.circle(img, tuple(int(round(c)) for c in p), 3, color, -1, cv2.LINE_AA)
    names = list(series) + list(lines)
    lw = max(cv2.getTextSize(name, font, fs, 1)[0][0] for name in names)
    bw, bh = lw + 32, 14 * len(names) + 2                      # the legend box
    bx, by = _legend_place(np.any(img != before, axis=2), (x0, y0, x1, y1), bw, bh)
    cv2.rectangle(img, (bx, by), (bx + bw, by + bh), (255, 255, 255), -1)
    for k, name in enumerate(names):
        color = PALETTE[k % len(PALETTE)]
        (tw, th), _ = cv2.getTextSize(name, font, fs, 1)
        yy = by + 12 + 14 * k
        xx = bx + 4
        if k < n_series:
            cv2.line(img, (xx, yy - th // 2), (xx + 18, yy - th // 2), color, 2, cv2.LINE_AA)
        else:
            _dashed_hline(img, xx, xx + 18, yy - th // 2, color, dash=4)
        cv2.putText(img, name, (xx + 22, yy), font, fs, (30, 30, 30), 1, cv2.LINE_AA)
    return img


def plot_xy(series: dict[str, tuple[Sequence[float], Sequence[float]]], size: tuple[int, int] = (480, 360),
            title: str = "", xlabel: str = "x", ylabel: str = "y", points: bool = False,
            equal: bool = False) -> np.ndarray:
    """A plot of named (x, y) series as an RGB uint8 image of size (W, H), with ticks, axis labels,
    a title and a legend. points=True draws dots instead of lines; equal=True gives both axes the same
    scale (a top view in metres keeps its shape)."""
    if not isinstance(series, dict) or not series:
        raise ValueError("series must be a non-empty dict {name: (xs, ys)}")
    if (not isinstance(size, (tuple, list)) or len(size) != 2
            or not all(isinstance(v, (int, np.integer)) and v >= 160 for v in size)):
        raise ValueError(f"size must be (width, height) in pixels, each >= 160, got {size!r}")
    data = {}
    for name, xy in series.items():
        try:
            x, y = (np.asarray(v, dtype=np.float64).reshape(-1) for v in xy)
        except (TypeError, ValueError):
            raise ValueError(f"series {name!r} must be a pair (xs, ys) of number lists") from None
        if x.shape != y.shape or not np.isfinite(x).all() or not np.isfinite(y).all() or x.size == 0:
            raise ValueError(f"series {name!r}: xs and ys must be finite, non-empty and of one length, "
                             f"got {x.shape} and {y.shape}")
        data[str(name)] = (x, y)
    W, H = int(size[0]), int(size[1])
    img = np.full((H, W, 3), 255, np.uint8)
    font, fs = cv2.FONT_HERSHEY_SIMPLEX, 0.38
    x0, x1, y0, y1 = 74, W - 12, 26 if title else 10, H - 36
    xs = np.concatenate([x for x, _ in data.values()])
    ys = np.concatenate([y for _, y in data.values()])
    lo = np.array([xs.min(), ys.min()])
    hi = np.array([xs.max(), ys.max()])
    span = np.where(hi - lo > 1e-12, hi - lo, 1.0)
    lo, hi = lo - 0.06 * span, hi + 0.06 * span
    if equal:   # metres per pixel the same on both axes
        scale = max((hi[0] - lo[0]) / (x1 - x0), (hi[1] - lo[1]) / (y1 - y0))
        mid = (lo + hi) / 2
        lo = mid - scale * np.array([x1 - x0, y1 - y0]) / 2
        hi = mid + scale * np.array([x1 - x0, y1 - y0]) / 2

    def px(x, y):
        return (np.round(x0 + (np.asarray(x) - lo[0]) / (hi[0] - lo[0]) * (x1 - x0)).astype(np.int32),
                np.round(y1 - (np.asarray(y) - lo[1]) / (hi[1] - lo[1]) * (y1 - y0)).astype(np.int32))

    for t in _nice_ticks(lo[1], hi[1]):
        yy = int(px(lo[0], t)[1])
        cv2.line(img, (x0, yy), (x1, yy), (232, 232, 232), 1)
        (tw, th), _ = cv2.getTextSize(_fmt(t), font, fs, 1)
        cv2.putText(img, _fmt(t), (x0 - 5 - tw, yy + th // 2), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
    for t in _nice_ticks(lo[0], hi[0], 6):
        xx = int(px(t, lo[1])[0])
        cv2.line(img, (xx, y0), (xx, y1), (232, 232, 232), 1)
        (tw, th), _ = cv2.getTextSize(_fmt(t), font, fs, 1)
        cv2.putText(img, _fmt(t), (xx - tw // 2, y1 + 6 + th), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.rectangle(img, (x0, y0), (x1, y1), (60, 60, 60), 1)
    (tw, th), _ = cv2.getTextSize(xlabel, font, fs, 1)
    cv2.putText(img, xlabel, ((x0 + x1 - tw) // 2, H - 6), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
    _put_ylabel(img, ylabel, 2, (y0 + y1) // 2, font, fs)
    if title:
        (tw, th), _ = cv2.getTextSize(title, font, fs + 0.1, 1)
        cv2.putText(img, title, (max(2, (W - tw) // 2), y0 - 9), font, fs + 0.1, (0, 0, 0), 1, cv2.LINE_AA)
    lw = max(cv2.getTextSize(name, font, fs, 1)[0][0] for name in data)
    cv2.rectangle(img, (x1 - lw - 34, y0 + 2), (x1 - 2, y0 + 4 + 14 * len(data)), (255, 255, 255), -1)
    for k, name in enumerate(data):
        yy, xx = y0 + 14 + 14 * k, x1 - lw - 30
        cv2.line(img, (xx, yy - 4), (xx + 18, yy - 4), PALETTE[k % len(PALETTE)], 2, cv2.LINE_AA)
        cv2.putText(img, name, (xx + 22, yy), font, fs, (30, 30, 30), 1, cv2.LINE_AA)
    # the data last, so that no point hides under the legend
    for k, (name, (x, y)) in enumerate(data.items()):
        color = PALETTE[k % len(PALETTE)]
        u, v = px(x, y)
        if points or len(x) == 1:
            for a, b in zip(u, v):
                cv2.circle(img, (int(a), int(b)), 3, color, -1, cv2.LINE_AA)
        else:
            cv2.polylines(img, [np.stack([u, v], 1).reshape(-1, 1, 2)], False, color, 2, cv2.LINE_AA)
    return img


# --------------------------------------------------------------------------------------------------
# files and display


def plot_intervals(groups: dict[str, dict[str, Sequence[float]]], size: tuple[int, int] = (560, 320),
                   title: str = "", xlabel: str = "", ylabel: str = "",
                   ylim: tuple[float, float] | None = None) -> np.ndarray:
    """Estimates with their intervals, per category and series, as an RGB uint8 image of size (W, H):
    e.g. step success (%) with its Wilson 95 % interval per task (categories) and condition (series).

    groups: {series: {category: (value, lo, hi)}}; categories sit along the x axis in order of first
    appearance, each holding one bar (up to the value) per series side by side, with the interval
    [lo, hi] as a black bar with caps. A missing or NaN entry leaves its place empty. ylim: the y
    range (default: 0 or the lowest lo, to the highest hi). The legend names the series.
    """
    if not isinstance(groups, dict) or not groups or not all(isinstance(g, dict) for g in groups.values()):
        raise ValueError("groups must be a non-empty dict {series: {category: (value, lo, hi)}}")
    if (not isinstance(size, (tuple, list)) or len(size) != 2
            or not all(isinstance(v, (int, np.integer)) and v >= 120 for v in size)):
        raise ValueError(f"size must be (width, height) in pixels, each >= 120, got {size!r}")
    cats: list[str] = []
    vals: dict[str, dict[str, tuple[float, float, float]]] = {}
    for s, g in groups.items():
        vals[str(s)] = {}
        for c, v in g.items():
            try:
                t = tuple(float(e) for e in v)
            except (TypeError, ValueError):
                raise ValueError(f"entry {s!r} / {c!r} must be (value, lo, hi) numbers, got {v!r}") from None
            if len(t) != 3:
                raise ValueError(f"entry {s!r} / {c!r} must be (value, lo, hi), got {len(t)} numbers")
            if all(math.isfinite(e) for e in t) and not t[1] <= t[0] <= t[2]:
                raise ValueError(f"entry {s!r} / {c!r}: the interval [{t[1]:g}, {t[2]:g}] must hold the value {t[0]:g}")
            vals[str(s)][str(c)] = t
            if str(c) not in cats:
                cats.append(str(c))
    finite = [e for g in vals.values() for t in g.values() if all(math.isfinite(e) for e in t) for e in t]
    if not finite:
        raise ValueError("nothing to plot: every entry is NaN")
    if ylim is None:
        lo, hi = min(0.0, min(finite)), max(finite)
    else:
        if len(ylim) != 2 or not all(math.isfinite(float(e)) for e in ylim) or float(ylim[1]) <= float(ylim[0]):
            raise ValueError(f"ylim must be (low, high) with low < high, got {ylim!r}")
        lo, hi = float(ylim[0]), float(ylim[1])
    if hi <= lo:
        hi = lo + 1.0
    W, H = int(size[0]), int(size[1])
    img = np.full((H, W, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    fs = 0.35 if W < 400 else 0.4
    lw = max(cv2.getTextSize(s, font, fs, 1)[0][0] for s in [*vals, "95 % CI"])
    left, right, top, bottom = 44 + (16 if ylabel else 0), lw + 36, 24 if title else 10, 34
    x0, x1, y0, y1 = left, W - right, top, H - bottom
    if x1 - x0 < 40:
        raise ValueError(f"size {size!r} leaves no room for the plot beside the legend; make it wider")

    def py(v: float) -> int:
        return int(round(y1 - (min(max(v, lo), hi) - lo) / (hi - lo) * (y1 - y0)))

    for t in _nice_ticks(lo, hi):
        cv2.line(img, (x0, py(t)), (x1, py(t)), (230, 230, 230), 1)
        txt = _fmt(t)
        (tw, th), _ = cv2.getTextSize(txt, font, fs, 1)
        cv2.putText(img, txt, (x0 - 5 - tw, py(t) + th // 2), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
    cell = (x1 - x0) / len(cats)
    n = len(vals)
    bar = max(2, int(cell * 0.8 / n))
    for ci, c in enumerate(cats):
        mid = x0 + (ci + 0.5) * cell
        (tw, th), _ = cv2.getTextSize(c, font, fs, 1)
        cv2.putText(img, c, (int(mid - tw / 2), y1 + 6 + th), font, fs, (60, 60, 60), 1, cv2.LINE_AA)
        for si, s in enumerate(vals):
            t = vals[s].get(c)
            if t is None or not all(math.isfinite(e) for e in t):
                continue
            xa = int(round(mid - n * bar / 2 + si * bar))
            light = tuple(int(255 - 0.45 * (255 - ch)) for ch in PALETTE[si % len(PALETTE)])
            cv2.rectangle(img, (xa + 1, py(t[0])), (xa + bar - 1, py(lo)), light, -1)
            cv2.line(img, (xa + 1, py(t[0])), (xa + bar - 1, py(t[0])), PALETTE[si % len(PALETTE)], 2)
            xm, cap = xa + bar // 2, max(2, bar // 4)
            cv2.line(img, (xm, py(t[1])), (xm, py(t[2])), (20, 20, 20), 1, cv2.LINE_AA)
            for e in (t[1], t[2]):
                cv2.line(img, (xm - cap, py(e)), (xm + cap, py(e)), (20, 20, 20), 1, cv2.LINE_AA)
    _frame_and_labels(img, (x0, y0, x1, y1), top, xlabel, ylabel, title, font, fs)
    for k, s in enumerate(vals):
        yy = y0 + 14 + 14 * k
        cv2.rectangle(img, (x1 + 8, yy - 9), (x1 + 24, yy), PALETTE[k % len(PALETTE)], -1)
        cv2.putText(img, s, (x1 + 28, yy), font, fs, (30, 30, 30), 1, cv2.LINE_AA)
    yy = y0 + 14 + 14 * n + 6
    cv2.line(img, (x1 + 16, yy - 10), (x1 + 16, yy), (20, 20, 20), 1)
    for e in (yy - 10, yy):
        cv2.line(img, (x1 + 13, e), (x1 + 19, e), (20, 20, 20), 1)
    cv2.putText(img, "95 % CI", (x1 + 28, yy), font, fs, (30, 30, 30), 1, cv2.LINE_AA)
    return img


# --------------------------------------------------------------------------------------------------
# files and display


def to_png_bytes(img: np.ndarray) -> bytes:
    """Encode an image (anything to_rgb accepts) as PNG bytes."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(to_rgb(img), cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("OpenCV could not encode the image as PNG")
    return buf.tobytes()


def write_png(path: str | os.PathLike, img: np.ndarray) -> Path:
    """Write an image as PNG, atomically (temp file, then rename). Returns the path."""
    data = to_png_bytes(img)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


VIDEO_FOURCC = "VP90"   # VP9 in a WebM file: what Chromium (and so JupyterLab's output) plays


@contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence the C-level stderr for a moment: OpenCV's FFMPEG backend prints that the tag 'VP90' is
    "not supported" for WebM and then writes VP9 anyway (it picks the codec by the file's format), a
    line a student should not have to read in every notebook output. The C library writes to file
    descriptor 2 whatever sys.stderr is (a Jupyter kernel forwards that descriptor to the output)."""
    fd = 2
    try:
        saved = os.dup(fd)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def write_video(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float = 10) -> Path:
    """Write frames (each anything to_rgb accepts, all of one size) as a VP9 WebM video, atomically.

    VP9 WebM (fourcc VP90) plays in Chromium, Firefox and JupyterLab's output (show_video); MPEG-4
    part 2 (mp4v) does not play in Chromium, so the path must end in .webm. Returns the path.
    """
    path = Path(path)
    if path.suffix.lower() != ".webm":
        raise ValueError(f"write_video writes VP9 WebM, so the path must end in .webm, got {path.name!r}")
    frames = list(frames)
    if not frames:
        raise ValueError("write_video needs at least one frame")
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    rgbs = [to_rgb(f) for f in frames]
    h, w = rgbs[0].shape[:2]
    for i, f in enumerate(rgbs):
        if f.shape[:2] != (h, w):
            raise ValueError(f"all frames must have one size; frame 0 is {h}x{w}, frame {i} is "
                             f"{f.shape[0]}x{f.shape[1]}")
    with atomic_path(path, suffix=".webm") as tmp:
        with _quiet_stderr():
            writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*VIDEO_FOURCC), float(fps), (w, h))
        if not writer.isOpened():
            raise RuntimeError("OpenCV cannot write VP9 WebM video here (this cv2 build has no FFMPEG "
                               "VP9 encoder); write the frames as PNGs with write_png instead")
        try:
            for f in rgbs:
                writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        finally:
            writer.release()
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise RuntimeError(f"OpenCV wrote an empty video for {path}; this cv2 build cannot encode VP9")
    return path


def show_video(path: str | os.PathLike, width: int | None = None) -> None:
    """Display a WebM video (write_video's) inline in Jupyter, embedded in the output so that it plays
    in a saved notebook too. Outside IPython it does nothing. Returns None."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no video file at {path}")
    _display("webm", path.read_bytes(), width)


def _display(kind: str, data: bytes, width: int | None) -> None:
    """Show PNG or WebM bytes inline in Jupyter (nothing outside IPython); returns None."""
    if width is not None and (not isinstance(width, (int, np.integer)) or width < 1):
        raise ValueError(f"width must be a positive integer number of pixels or None, got {width!r}")
    try:
        from IPython import get_ipython
        from IPython.display import Image, Video, display
    except ImportError:
        return None
    if get_ipython() is None:
        return None
    if kind == "png":
        display(Image(data=data, format="png", width=width))
    else:
        display(Video(data, embed=True, mimetype="video/webm", width=width,
                      html_attributes="controls loop autoplay muted"))
    return None


def show(img_or_list: np.ndarray | Sequence[np.ndarray], width: int | None = None) -> None:
    """Display an image (or a list of images, tiled in a row) inline in Jupyter as PNG.

    Outside IPython it does nothing. Returns None, so a cell ending in show(...) prints no repr.
    """
    if isinstance(img_or_list, np.ndarray) and img_or_list.dtype != object:
        img = to_rgb(img_or_list)
    else:
        img = tile(list(img_or_list))
    return _display("png", to_png_bytes(img), width)

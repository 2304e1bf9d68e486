"""t2f_lite.viz.images: OpenCV-only overlays, markers, tiles, plots, PNG and WebM files, Jupyter display."""
from __future__ import annotations

import subprocess
import sys

import cv2
import numpy as np
import pytest

from t2f_lite.viz import images
from video_play import assert_plays_in_chromium, chromium_result, decode


@pytest.fixture
def rgb():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)


def test_overlay_heatmap_blends_colormap(rgb):
    heat = np.zeros(rgb.shape[:2])
    heat[10:20, 30:40] = 1.0
    assert np.array_equal(images.overlay_heatmap(rgb, heat, alpha=0.0), rgb)
    full = images.overlay_heatmap(rgb, heat, alpha=1.0)
    assert full.dtype == np.uint8 and full.shape == rgb.shape
    # JET: 1.0 is dark red, 0.0 dark blue, in RGB order
    r, g, b = full[15, 35].astype(int)
    assert r > 100 and r > 3 * b and g < 50
    r, g, b = full[0, 0].astype(int)
    assert b > 100 and b > 3 * r
    half = images.overlay_heatmap(rgb, heat, alpha=0.5).astype(int)
    assert np.abs(half - (rgb.astype(int) + full.astype(int)) / 2).max() <= 1


@pytest.mark.parametrize("heat, alpha, text", [
    (np.zeros((48, 63)), 0.5, "shape"),
    (np.full((48, 64), np.nan), 0.5, "NaN"),
    (np.full((48, 64), 3.0), 0.5, r"\[0, 1\]"),
    (np.zeros((48, 64), np.uint8), 0.5, "float"),
    (np.zeros((48, 64)), 1.5, "alpha"),
])
def test_overlay_heatmap_bad_input(rgb, heat, alpha, text):
    with pytest.raises(ValueError, match=text):
        images.overlay_heatmap(rgb, heat, alpha)


def test_overlay_rejects_non_rgb():
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        images.overlay_heatmap(np.zeros((8, 8), np.uint8), np.zeros((8, 8)))
    with pytest.raises(ValueError, match="uint8"):
        images.overlay_heatmap(np.zeros((8, 8, 3)), np.zeros((8, 8)))


def test_draw_markers():
    img = np.zeros((100, 100, 3), np.uint8)
    out = images.draw_markers(img, pick=(20, 30), place=(80, 70))
    assert out is not img and img.max() == 0  # the input is not drawn on
    assert tuple(out[30, 20]) == images.PICK_COLOR  # disc centre at (u, v) = (column, row)
    assert tuple(out[70, 80]) == images.PLACE_COLOR  # cross centre
    assert out[50, 50].max() > 0  # the arrow passes midway
    only_pick = images.draw_markers(img, pick=(20, 30))
    assert tuple(only_pick[30, 20]) == images.PICK_COLOR and only_pick[50, 50].max() == 0
    assert np.array_equal(images.draw_markers(img), img)
    with pytest.raises(ValueError, match="pick"):
        images.draw_markers(img, pick=(np.nan, 3))
    with pytest.raises(ValueError, match="place"):
        images.draw_markers(img, place=(1, 2, 3))


def test_label_writes_text_top_left(rgb):
    out = images.label(np.zeros((60, 120, 3), np.uint8), "hello")
    assert out[:20, :60].max() > 200 and out[40:].max() == 0
    assert images.label(rgb, "a\nb").shape == rgb.shape
    with pytest.raises(ValueError, match="string"):
        images.label(rgb, 3)


def test_to_rgb_conversions():
    depth = np.full((10, 12), 1.0, np.float32)
    depth[2:5, 2:5] = 0.9
    depth[0, 0] = np.nan
    d = images.depth_to_rgb(depth)
    assert d.shape == (10, 12, 3) and d.dtype == np.uint8
    assert d[0, 0].max() == 0  # no depth is black
    assert d[3, 3].astype(int).sum() > d[8, 8].astype(int).sum()  # nearer is brighter
    assert images.depth_to_rgb(np.full((4, 4), np.nan)).max() == 0
    m = images.mask_to_rgb(np.eye(4, dtype=bool))
    assert m[1, 1].tolist() == [255, 255, 255] and m[0, 1].tolist() == [0, 0, 0]
    gray = np.arange(16, dtype=np.uint8).reshape(4, 4)
    assert np.array_equal(images.to_rgb(gray)[..., 2], gray)
    assert images.to_rgb(np.ones((3, 3, 3))).max() == 255
    for bad in (np.zeros((4, 4, 4), np.uint8), np.zeros((4,)), np.full((3, 3, 3), 2.0), np.zeros((0, 5))):
        with pytest.raises(ValueError):
            images.to_rgb(bad)


def test_tile_grid_and_mixed_inputs(rgb):
    depth = np.random.default_rng(1).uniform(0.9, 1.0, size=(48, 64)).astype(np.float32)
    mask = depth > 0.95
    strip = images.tile([rgb, depth, mask], pad=2)
    assert strip.shape == (48, 3 * 64 + 2 * 2, 3) and strip.dtype == np.uint8
    assert np.array_equal(strip[:, :64], rgb)
    assert np.array_equal(strip[:, 2 * 66:], images.mask_to_rgb(mask))
    grid = images.tile([rgb] * 5, cols=2, pad=3)
    assert grid.shape == (3 * 48 + 2 * 3, 2 * 64 + 3, 3)
    assert grid[-48:, -64:].min() == 255  # the sixth cell is empty background
    small = images.tile([rgb, np.zeros((10, 10, 3), np.uint8)], pad=0)
    assert small.shape == (48, 128, 3)
    with pytest.raises(ValueError, match="at least one"):
        images.tile([])
    with pytest.raises(ValueError, match="image 1"):
        images.tile([rgb, np.zeros((4, 4, 5), np.uint8)])
    with pytest.raises(ValueError, match="cols"):
        images.tile([rgb], cols=0)


def test_plot_curve():
    ys = {"train": list(np.exp(-np.arange(30) / 8.0)), "val": [np.nan if i % 3 else 0.5 for i in range(30)]}
    img = images.plot_curve(ys, size=(320, 200), title="loss")
    assert img.shape == (200, 320, 3) and img.dtype == np.uint8
    blue, orange = np.array(images.PALETTE[0]), np.array(images.PALETTE[1])
    assert (np.abs(img.astype(int) - blue).sum(axis=2) < 30).sum() > 100  # the train line is drawn
    assert (np.abs(img.astype(int) - orange).sum(axis=2) < 30).sum() > 20  # val dots and legend
    assert images.plot_curve({"flat": [2.0] * 5}).shape == (320, 480, 3)
    assert images.plot_curve({"one": [1.0]}, logy=True).shape == (320, 480, 3)
    for bad, text in [({}, "non-empty"), ({"a": [np.nan]}, "nothing to plot"), ({"a": ["x"]}, "numbers")]:
        with pytest.raises(ValueError, match=text):
            images.plot_curve(bad)
    with pytest.raises(ValueError, match="size"):
        images.plot_curve({"a": [1, 2]}, size=(10, 10))


def test_plot_curve_legend_avoids_the_data():
    """The legend sits in a corner the curves leave free: top right for a falling curve, top left
    for a rising one (whose end is at the top right)."""
    def legend_left(ys):
        img = images.plot_curve(ys, size=(320, 200))
        inside = img[13:163, 61:305].astype(int)       # the plot area (58..308 x 10..166) within its frame
        text = np.all(inside < 80, axis=2)             # dark: only the legend's label is, in there
        cols = np.nonzero(text.any(axis=0))[0]
        rows = np.nonzero(text.any(axis=1))[0]
        assert cols.size and rows.max() < 75           # drawn, in the top half
        return cols.mean() < 122
    assert not legend_left({"falling": list(np.linspace(1.0, 0.0, 40))})
    assert legend_left({"rising": list(np.linspace(0.0, 1.0, 40))})


def test_plot_curve_x_values_reference_lines_and_labels():
    ys = {"train": [0.3, 0.2, 0.15], "held-out": [0.25, 0.18]}
    img = images.plot_curve(ys, x={"train": [25, 75, 125], "held-out": [100, 150]}, hlines={"floor": 0.1},
                            logy=True, ylabel="loss (nats)", marks=("held-out",), xlim=(0, 150))
    green = np.array(images.PALETTE[2])                       # the reference line: the colour after the series
    assert (np.abs(img.astype(int) - green).sum(axis=2) < 30).sum() > 100
    assert img[60:260, :16].min() < 128                          # the y label, written upwards at the left
    with pytest.raises(ValueError, match="x values"):
        images.plot_curve(ys, x={"train": [1, 2]})
    with pytest.raises(ValueError, match="naming series"):
        images.plot_curve(ys, x={"other": [1, 2, 3]})
    with pytest.raises(ValueError, match="hline"):
        images.plot_curve(ys, hlines={"floor": 0.0}, logy=True)


def test_plot_intervals():
    groups = {"SI": {"DSF": (100.0, 72.2, 100.0), "TF": (50.0, 23.7, 76.3)}, "UT": {"TF": (20.0, 5.7, 51.0)}}
    img = images.plot_intervals(groups, title="step success", ylabel="step success (%)", ylim=(0, 100))
    assert img.shape == (320, 560, 3) and img.dtype == np.uint8
    blue, orange = np.array(images.PALETTE[0]), np.array(images.PALETTE[1])
    assert (np.abs(img.astype(int) - blue).sum(axis=2) < 30).sum() > 50      # SI's bars and legend
    assert (np.abs(img.astype(int) - orange).sum(axis=2) < 30).sum() > 20    # UT's one bar and legend
    assert images.plot_intervals({"a": {"x": (float("nan"),) * 3, "y": (1.0, 0.5, 2.0)}}).shape == (320, 560, 3)
    for bad, text in [({}, "non-empty"), ({"a": {"x": (1.0, 2.0)}}, "value, lo, hi"),
                      ({"a": {"x": (3.0, 0.0, 2.0)}}, "must hold"), ({"a": {"x": (float("nan"),) * 3}}, "nothing")]:
        with pytest.raises(ValueError, match=text):
            images.plot_intervals(bad)
    with pytest.raises(ValueError, match="ylim"):
        images.plot_intervals(groups, ylim=(1, 0))


def test_png_roundtrip_atomic_and_bgr_order(tmp_path, rgb):
    path = images.write_png(tmp_path / "a.png", rgb)
    back = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert np.array_equal(back[..., ::-1], rgb)  # stored as BGR, so RGB in our API
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]  # no temp file left
    data = images.to_png_bytes(rgb)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError):
        images.write_png(tmp_path / "b.png", np.zeros((3, 3, 7), np.uint8))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]


def test_webm_decodes_back(tmp_path, rgb):
    frames = [np.roll(rgb, k, axis=1) for k in range(6)]
    path = images.write_video(tmp_path / "v.webm", frames, fps=5)
    assert path.stat().st_size > 0
    assert [p.name for p in tmp_path.iterdir()] == ["v.webm"]
    assert path.read_bytes()[:4] == b"\x1a\x45\xdf\xa3" and b"V_VP9" in path.read_bytes()  # WebM, VP9
    assert decode(path) == (6, rgb.shape[:2])
    with pytest.raises(ValueError, match="at least one"):
        images.write_video(tmp_path / "w.webm", [])
    with pytest.raises(ValueError, match="one size"):
        images.write_video(tmp_path / "w.webm", [rgb, rgb[:10]])
    with pytest.raises(ValueError, match=r"\.webm"):
        images.write_video(tmp_path / "w.mp4", frames)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.webm"]


def test_webm_writer_prints_nothing(tmp_path):
    """OpenCV's FFMPEG backend says the tag VP90 is "not supported" for WebM on fd 2 and writes VP9
    anyway: write_video keeps that line out of the process's stderr (a notebook's output)."""
    code = ("import numpy as np; from t2f_lite.viz import images; "
            f"images.write_video({str(tmp_path / 'q.webm')!r}, [np.zeros((16, 16, 3), np.uint8)] * 3, fps=3)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "FFMPEG" not in proc.stderr and "not supported" not in proc.stderr, proc.stderr
    assert decode(tmp_path / "q.webm") == (3, (16, 16))


def test_webm_plays_in_chromium_and_mp4v_does_not(tmp_path, rgb):
    frames = [np.roll(rgb, 4 * k, axis=1) for k in range(24)]
    path = images.write_video(tmp_path / "v.webm", frames, fps=12)
    res = assert_plays_in_chromium(path, rgb.shape[:2])
    assert res["duration"] == pytest.approx(2.0, abs=0.1)
    # the control: the old MPEG-4 part 2 file is refused (media error 4, source not supported)
    h, w = rgb.shape[:2]
    writer = cv2.VideoWriter(str(tmp_path / "old.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 12.0, (w, h))
    for f in frames:
        writer.write(f)
    writer.release()
    assert chromium_result(tmp_path / "old.mp4")["error"] == 4


def test_show_video_outside_ipython_is_harmless(tmp_path, rgb):
    path = images.write_video(tmp_path / "v.webm", [rgb, rgb], fps=2)
    assert images.show_video(path) is None
    with pytest.raises(ValueError, match="no video"):
        images.show_video(tmp_path / "missing.webm")


def test_show_outside_ipython_is_harmless(rgb):
    assert images.show(rgb) is None
    assert images.show([rgb, rgb[..., 0]], width=100) is None


def test_viz_never_imports_matplotlib():
    code = "import sys, t2f_lite.viz.images; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr

"""Checks of a written video, shared by the tests: OpenCV decodes it back, and, where headless Chromium
is installed, a browser plays it (what JupyterLab's output and a web page need)."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import cv2
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

PAGE = """<!doctype html><html><body><div id="out">pending</div>
<video id="v" muted preload="auto" src="{src}"></video>
<script>
const v = document.getElementById("v"), out = document.getElementById("out");
function report(state) {{
  out.textContent = "RESULT " + JSON.stringify({{state: state, readyState: v.readyState,
    error: v.error ? v.error.code : null, width: v.videoWidth, height: v.videoHeight,
    duration: v.duration, currentTime: v.currentTime}});
}}
v.addEventListener("error", () => report("error"));
v.addEventListener("timeupdate", () => {{ if (v.currentTime > 0) report("played"); }});
v.addEventListener("loadeddata", () => {{ report("loaded"); v.play().catch(e => report("refused " + e.name)); }});
</script></body></html>
"""


def decode(path: str | Path) -> tuple[int, tuple[int, int]]:
    """(number of frames OpenCV reads back, (height, width) of the first)."""
    cap = cv2.VideoCapture(str(path))
    n, size = 0, None
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        n += 1
        size = size or frame.shape[:2]
    cap.release()
    return n, size


def chromium_result(video: str | Path, budget_ms: int = 5000) -> dict:
    """Load `video` in a <video> element of a file:// page in headless Chromium, play it, and return
    what the page saw: {state: "played" | "loaded" | "error" | ..., readyState, error (the
    MediaError code), width, height, duration, currentTime}. Skips the calling test without Chromium."""
    if CHROMIUM is None:
        pytest.skip("headless Chromium is not installed (optional: apt-get install chromium)")
    video = Path(video).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        page = video.parent / f".play_{video.stem}.html"
        page.write_text(PAGE.format(src=video.name))
        try:
            out = subprocess.run(
                [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--mute-audio",
                 f"--user-data-dir={tmp}", f"--virtual-time-budget={budget_ms}", "--dump-dom",
                 page.as_uri()],
                capture_output=True, text=True, timeout=120)
        finally:
            page.unlink()
    found = re.search(r"RESULT (\{.*?\})</div>", out.stdout)
    assert found, f"the page reported nothing; chromium exit {out.returncode}: {out.stderr[-500:]}"
    return json.loads(found.group(1))


def assert_plays_in_chromium(video: str | Path, size: tuple[int, int]) -> dict:
    """Chromium decodes the video at (height, width) = size and its playback clock advances."""
    res = chromium_result(video)
    assert res["error"] is None, f"Chromium refused {Path(video).name}: media error {res['error']}"
    assert res["state"] == "played" and res["currentTime"] > 0, res
    assert (res["height"], res["width"]) == tuple(size), res
    return res

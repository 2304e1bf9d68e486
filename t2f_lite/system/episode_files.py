"""The episode folder of a run of algorithm 1 (pipeline.run): the strip of observations, masks and
heatmaps (PNG), the fold as a video (fold.webm: VP9 WebM, which browsers and JupyterLab play), the
UR5 folding in meshcat (robot.html), one URScript per sub-task and the JSON record. Every file is
written atomically (temp name, then rename)."""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from t2f_lite import io
from t2f_lite.robot import urscript
from t2f_lite.sim.cloth import THICKNESS_M, Cloth, copy_cloth
from t2f_lite.sim.rendering import render
from t2f_lite.system.pipeline import Episode
from t2f_lite.viz import images, scene3d


def _frame_cloth(cloth: Cloth, xyz: np.ndarray) -> Cloth:
    """A cloth whose particles sit at a fold frame (N, 3): xy from the frame, layer from its height
    (so the renderer draws the lifted flap above the rest)."""
    c = copy_cloth(cloth)
    c.pos = np.asarray(xyz[:, :2], dtype=np.float64).copy()
    c.layer = np.maximum(0, np.round(xyz[:, 2] / THICKNESS_M - 0.5)).astype(np.int64)
    return c


def fold_frames(ep: Episode, per_step: int = 24) -> list[np.ndarray]:
    """RGB frames (H, W, 3) of the whole fold: per step the observation, the flap swinging over
    (pick_place's hinge frames, at most `per_step`), the state after; for the WebM video."""
    out = []
    before = ep.initial
    for i, step in enumerate(ep.steps):
        title = f"step {i + 1}/{len(ep.steps)}"
        out.append(images.label(step["rgb"], title))
        frames = step["frames"] or []
        picks = np.linspace(0, len(frames) - 1, min(per_step, len(frames))).round().astype(int) if frames else []
        for k in picks:
            out.append(images.label(render(_frame_cloth(before, frames[k]), ep.size)[0], title))
        out.append(images.label(render(step["state"], ep.size)[0], title))
        before = step["state"]
    return out


def strip(ep: Episode) -> np.ndarray:
    """The episode strip (RGB): one row per step (observation with pick / place, mask and box,
    pick heatmap, place heatmap), then the final state (and the oracle's, for a known task)."""
    rows = []
    for i, s in enumerate(ep.steps):
        obs = images.label(images.draw_markers(s["rgb"], s["pick_px"], s["place_px"]), f"step {i + 1}")
        m = images.mask_to_rgb(s["mask"])
        if s["box"] is not None:
            u0, v0, u1, v1 = s["box"]
            cv2.rectangle(m, (u0, v0), (u1 - 1, v1 - 1), (0, 200, 0), 1)
        cells = [obs, images.label(m, "mask + box")]
        for key, name, px in (("heat_pick", "pick", s["pick_px"]), ("heat_place", "place", s["place_px"])):
            h = s[key]
            if h is None:
                cells.append(images.label(images.draw_markers(s["rgb"], px if name == "pick" else None,
                                                        px if name == "place" else None),
                                       f"{name} (policy: no heatmap)"))
            else:
                h = np.asarray(h, dtype=np.float64)
                h = h / h.max() if h.max() > 0 else h
                cells.append(images.label(images.overlay_heatmap(s["rgb"], h), f"{name} heatmap"))
        rows += cells
    final = [images.label(render(ep.final, ep.size)[0], "final")]
    if ep.oracle_states is not None:
        final.append(images.label(render(ep.oracle_states[-1], ep.size)[0], "oracle final"))
        final.append(images.label(np.zeros((ep.size, ep.size, 3), np.uint8),
                               f"MPD {1000 * ep.metrics['final_mpd_m']:.1f} mm\n"
                               f"IoU {ep.metrics['final_iou']:.3f}\n"
                               f"success: {ep.metrics['success']}"))
    return images.tile(rows + final, cols=4)


def record(ep: Episode) -> dict:
    """The JSON-friendly record of an episode (no images)."""
    def r(a, nd=5):
        return np.round(np.asarray(a, dtype=np.float64), nd).tolist()

    steps = []
    for s in ep.steps:
        tr = s["trajectory"]
        steps.append({"instruction": s["instruction"], "box": s["box"], "mask_area_px": int(s["mask"].sum()),
                      "pick_px": r(s["pick_px"], 2), "place_px": r(s["place_px"], 2),
                      "pick_world_m": r(s["pick_world"]), "place_world_m": r(s["place_world"]),
                      "pick_base_m": r(s["pick_base"]), "place_base_m": r(s["place_base"]),
                      "result": dict(s["result"]),
                      "trajectory": None if tr is None else {
                          "dt_s": tr.dt, "duration_s": float(tr.times[-1]), "q_rad": r(tr.q),
                          "gripper": r(tr.gripper, 0), "segment": [tr.segment_names[k] for k in tr.segment]},
                      "state_after": {"pos_m": r(s["state"].pos), "layer": s["state"].layer.tolist()}})
    return {"input": ep.input, "heard": ep.heard, "transcript": ep.transcript, "speech": ep.speech, "notes": ep.notes,
            "plan": ep.plan, "garment": ep.garment,
            "seed": ep.seed, "task": ep.task, "policy": ep.policy, "steps": steps, "metrics": ep.metrics,
            "success": ep.success, "timings_s": {k: round(v, 4) for k, v in ep.timings.items()}}


def write_episode(ep: Episode, out_dir: str | os.PathLike, html: bool = True) -> dict:
    """Write the episode folder (every file atomically): strip.png, fold.webm, robot.html (the UR5
    folding in meshcat; skipped with html=False), step_K.urscript per step, episode.json.
    Returns {name: path}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {"strip": images.write_png(out / "strip.png", strip(ep)),
             "video": images.write_video(out / "fold.webm", fold_frames(ep), fps=12)}
    for i, s in enumerate(ep.steps):
        if s["trajectory"] is not None:
            files[f"urscript_{i + 1}"] = urscript.write_urscript(out / f"step_{i + 1}.urscript",
                                                                 s["trajectory"], name=f"t2f_step_{i + 1}")
    if html and any(s["trajectory"] is not None for s in ep.steps):
        files["html"] = write_robot_html(ep, out / "robot.html")
    files["json"] = io.write_json(out / "episode.json", record(ep))
    return {k: str(v) for k, v in files.items()}


def write_robot_html(ep: Episode, path: str | os.PathLike) -> Path:
    """The UR5 folding as one self-contained meshcat page: the joint trajectories of all steps in a
    row, with the cloth key frames (states and fold frames) spread over the animation."""
    q = np.concatenate([s["trajectory"].q for s in ep.steps if s["trajectory"] is not None])
    states = [np.concatenate([ep.initial.pos, ep.initial.height[:, None]], 1)]
    for s in ep.steps:
        if s["frames"]:
            states += [s["frames"][k] for k in np.linspace(0, len(s["frames"]) - 1, 3).round().astype(int)]
        st = s["state"]
        states.append(np.concatenate([st.pos, st.height[:, None]], 1))
    vis = scene3d.build_scene(q=q[0], cloth_positions=states[0], cloth_faces=ep.initial.faces,
                              cloth_heights=None)
    try:
        vis["cloth"].delete()  # the animation's key frames show the cloth
        scene3d.animate(vis, q, cloth_states=states, cloth_faces=ep.initial.faces, stride=4,
                        max_cloth_keyframes=len(states))
        scene3d.static_html(vis, path)
    finally:
        scene3d.close(vis)
    return Path(path)

"""Expert demonstrations D = {zeta_i}, zeta_i = {(o_t, l_t, a_t)} (paper section III-E, eq. 13).

Every demonstration is one sub-task of one expert episode: the RGB-D observation before the step,
the instruction, the pick and place pixels. The Gaussian ground-truth heatmaps Q^gt_pick and
Q^gt_place (sigma 5 px at 224 px, peak 1, as in BiFold's ground-truth heatmaps) are made by
gaussian_heatmap when training draws a batch (training/step.make_batch); training reads a folder
with training/demos.load_folders (images packed in memory, demos.PackedRows).

Splits (section IV-B):
- train: the benchmark checkpoint's data: seen wording, every plan and mirror variant of tasks.py,
  unseen-task steps never stored (the steps after one are stored: tasks.training_plans,
  docs/data_splits.md); garment seeds below TEST_SEED_BASE;
- full and open: the full checkpoint's data (a product, not a benchmark: it knows every sub-task the
  planner can write): "full" stores every step of the five tasks' plans and variants, the
  unseen-task combinations included; "open" stores open plans (tasks.open_plan: 1 to 4 folds of
  random pairs of the garment's named parts, each from the state the earlier ones left). Seen
  wording, garment seeds below TEST_SEED_BASE, as train;
- test SI / UI / UT: the plans' seen-task steps in seen wording (SI) or unseen wording (UI), and the
  unseen-task steps in seen wording (UT); garment seeds from TEST_SEED_BASE on.
- `--noise-mm` (training splits only): the expert executes every step with Gaussian noise on its
  pick and place points and each record keeps the clean expert action on the state it sees (DART;
  episode): the same steps and wordings, from the slightly wrong folds a policy leaves behind.

On disk (a folder):
- shard_00000.npz ...: arrays rgb (K, H, W, 3) uint8, depth (K, H, W) float32, pick (K, 2) and
  place (K, 2) float32 pixels (u, v), keypoints (K, N_KEYPOINTS, 2) float32: the pixel of every
  named keypoint of the garment in garments.keypoint_names order (the pretraining captions of
  pretrain.py name them), targets (K, N_KEYPOINTS, 2) float32 and covered (K, N_KEYPOINTS) bool:
  every keypoint's place pixel and whether a fold covers it (keypoint_targets: the labels of a
  query about any pair of the parts in sight; no shipped recipe trains on them); written compressed, to a temp name, then renamed;
- index.json: {"format": "t2f_lite-demos-1", "image_size", "n", "shards": [{"file", "n"}],
  "demos": [{"shard", "row", "task", "garment", "step", "condition", "instruction", "pick_part",
  "place_part", "seed"}]}, written last (atomically), so a folder with an index is complete.
"""
from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from t2f_lite.data import language as L
from t2f_lite.data.tasks import TASK_NAMES, TASKS, open_plan, oracle_action, training_plans
from t2f_lite.io import atomic_path, write_json
from t2f_lite.sim.camera import CAMERA_HEIGHT_M, IMAGE_SIZE, project
from t2f_lite.sim.cloth import is_covered, keypoint_xy, make_garment, pick_place
from t2f_lite.sim.garments import GARMENT_KINDS, keypoint_names
from t2f_lite.sim.rendering import check_image_size, render

FORMAT = "t2f_lite-demos-1"
TEST_SEED_BASE = 1_000_000
SHARD_SIZE = 64
CONDITIONS = ("train", "SI", "UI", "UT", "full", "open")    # the index seeds each shard: append only
TRAIN_SPLITS = ("train", "full", "open")                     # what a training run may read
BENCHMARK_SPLITS = ("train",)                                # ... the benchmark checkpoint's
N_KEYPOINTS = max(len(keypoint_names(k)) for k in GARMENT_KINDS)


def gaussian_heatmap(uv: np.ndarray, size: int = IMAGE_SIZE, sigma_px: float | None = None) -> np.ndarray:
    """The ground truth of eq. 14 (the one function that makes it: training's targets come from here):
    a Gaussian of peak 1 at pixel uv = (u, v) -> (H, W) float32, or at each row of uv (B, 2) ->
    (B, H, W) float32.

    sigma defaults to 5 px at 224 px, scaled with the image size.
    """
    uv = np.asarray(uv, dtype=np.float64)
    one = uv.shape == (2,)
    if not (one or (uv.ndim == 2 and uv.shape[1] == 2)):
        raise ValueError(f"heatmap centres must be (2,) or (B, 2) pixels (u, v), got shape {uv.shape}")
    uv = uv.reshape(-1, 2)
    if not np.all(np.isfinite(uv)):
        raise ValueError(f"heatmap centre must be finite, got {uv.tolist()}")
    if not isinstance(size, (int, np.integer)) or isinstance(size, bool) or size < 1:
        raise ValueError(f"heatmap size must be an integer >= 1, got {size!r}")
    s = 5.0 * size / 224.0 if sigma_px is None else float(sigma_px)
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"heatmap sigma must be a finite number of pixels > 0, got {sigma_px!r}")
    x = np.arange(size, dtype=np.float64)
    gx = np.exp(-0.5 * ((x[None] - uv[:, 0:1]) / s) ** 2)                     # (B, W)
    gy = np.exp(-0.5 * ((x[None] - uv[:, 1:2]) / s) ** 2)                     # (B, H)
    out = (gy[:, :, None] * gx[:, None, :]).astype(np.float32)
    return out[0] if one else out


def surface_pixel(xy: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """The pixel (u, v) at which the camera sees the cloth or table surface above table point xy.

    Projects (x, y, z) with z read from the depth image at the first projection, so that the pixel
    and the depth there unproject to the same 3D point (pixel -> 3D, section III-D).
    """
    size = depth.shape[0]
    uv, _ = project(np.array([[xy[0], xy[1], 0.0]]), size)
    u, v = np.clip(np.round(uv[0]).astype(int), 0, size - 1)
    z = CAMERA_HEIGHT_M - float(depth[v, u])
    uv, _ = project(np.array([[xy[0], xy[1], z]]), size)
    return uv[0]


def check_noise(noise_m: float, condition: str = "train") -> float:
    """The expert's execution noise (metres, episode's noise_m), checked once for every entry point:
    a finite number >= 0, and 0 unless the demonstrations are training ones (the test splits are
    the protocol's clean expert states)."""
    if noise_m < 0 or not np.isfinite(noise_m):
        raise ValueError(f"execution noise must be a finite number >= 0, got {noise_m * 1000:g} mm")
    if noise_m and condition not in TRAIN_SPLITS:
        raise ValueError(f"execution noise is for training demonstrations only, not {condition!r}")
    return float(noise_m)


def check_train_split(demos: dict, what: str = "training", allowed: tuple = BENCHMARK_SPLITS) -> None:
    """Refuse an empty set, or demonstrations of another split than `allowed`, for training or
    pretraining: a test folder (SI / UI / UT) passed as --data would put unseen wording or
    unseen-task steps into training, and the full checkpoint's splits (full, open: the unseen-task
    combinations) do not belong in the benchmark checkpoint's. demos: a demos.load_demos
    dictionary (its "rgb" array and "condition" list)."""
    if len(demos.get("rgb", ())) == 0:
        raise ValueError(f"{what} needs at least one demonstration, got none")
    if "condition" not in demos:
        raise ValueError(f"{what} needs the demonstrations' split (the 'condition' of each; "
                         f"demos.load_demos and demos.demos_from_records give it)")
    bad = sorted({c for c in demos["condition"] if c not in allowed})
    if bad:
        test = [c for c in bad if c not in TRAIN_SPLITS]
        why = "test data" if test else "the full checkpoint's data, with the unseen-task combinations"
        splits = f"the {allowed[0]} split" if len(allowed) == 1 else f"the {' / '.join(allowed)} splits"
        raise ValueError(f"{what} takes demonstrations of {splits} only, and "
                         f"these hold {', '.join(bad)} ones ({why}): make training data with "
                         f"`python -m t2f_lite dataset --condition {allowed[0]}`"
                         + ("" if test else " (or train the full checkpoint: train --full)"))


def expert_pixels(cloth, sub, depth: np.ndarray, action: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The expert's pick and place pixels (u, v) float32 for sub-task `sub` on `cloth` as the
    camera sees it (depth (H, W)): the grasped particle projected at its height, the place point
    where the camera sees the surface above it (surface_pixel). action: the expert's (pick, place)
    table points if already computed (tasks.oracle_action)."""
    pick, place = oracle_action(cloth, sub) if action is None else action
    h = cloth.height[cloth.keypoints[sub.pick]]
    pick_px = project(np.array([[pick[0], pick[1], h]]), depth.shape[0])[0][0]
    return pick_px.astype(np.float32), surface_pixel(place, depth).astype(np.float32)


def episode(garment: str, steps: tuple, seed: int, size: int = IMAGE_SIZE, noise_m: float = 0.0) -> list[dict]:
    """Run the expert through `steps` on a `garment` from garment seed `seed`; one record per step.

    Each record: rgb, depth (the observation before the step), pick / place pixels, keypoints
    (N_KEYPOINTS, 2) pixels of every named keypoint (keypoint_pixels), the sub-task, and its index.
    Unseen-task steps are run too (the states after them are real), flagged.

    noise_m > 0 (a stated addition, DART: Laskey et al. 2017, "disturbances for augmenting robot
    trajectories"): the expert's executed pick and place points get Gaussian noise of this standard
    deviation (metres, per coordinate; drawn from a generator seeded by the garment seed), while
    every record keeps the clean expert action on the state it sees. Later steps then start from
    slightly wrong folds, as a policy's own steps leave them, and are labelled with the expert's
    correction: what a policy running a whole plan needs (pipeline.run), not the protocol, which
    compares every step from the expert's state.
    """
    noise_m = check_noise(noise_m)
    cloth = make_garment(garment, seed)
    noise = np.random.default_rng([int(seed), 13]) if noise_m > 0 else None
    out = []
    rgb, depth = render(cloth, size)
    keypoints = keypoint_pixels(cloth, size)
    for i, sub in enumerate(steps):
        pick, place = oracle_action(cloth, sub)
        pick_px, place_px = expert_pixels(cloth, sub, depth, (pick, place))
        targets, covered = keypoint_targets(cloth, depth)
        rec = {"rgb": rgb, "depth": depth, "pick": pick_px, "place": place_px, "keypoints": keypoints,
               "targets": targets, "covered": covered, "sub": sub, "step": i}
        if noise is not None:
            pick, place = pick + noise.normal(0.0, noise_m, 2), place + noise.normal(0.0, noise_m, 2)
        pick_place(cloth, pick, place)
        rgb, depth = render(cloth, size)
        keypoints = keypoint_pixels(cloth, size)
        out.append(rec)
    return out


def keypoint_pixels(cloth, size: int = IMAGE_SIZE) -> np.ndarray:
    """The pixels (N_KEYPOINTS, 2) float32 (u, v) of a cloth's named keypoints, in
    garments.keypoint_names order: each keypoint particle projected at its own height (as the pick
    pixel is), so a keypoint under a fold lies under the layer that covers it."""
    names = keypoint_names(cloth.kind)
    idx = [cloth.keypoints[n] for n in names]
    pts = np.column_stack([cloth.pos[idx], cloth.height[idx]])
    out = np.full((N_KEYPOINTS, 2), np.nan, np.float32)
    out[:len(names)] = project(pts, size)[0]
    return out


def keypoint_targets(cloth, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per named keypoint (garments.keypoint_names order, N_KEYPOINTS rows, NaN / False past the
    garment's own): the place pixel of "place it to the <part>" (N_KEYPOINTS, 2) float32, the
    surface the camera sees above the part's table point (surface_pixel), and whether the part is
    covered by a fold (N_KEYPOINTS,) bool (cloth.is_covered: it cannot be grasped). With the
    keypoints array they give any pair of named parts its expert pixels on this state."""
    names = keypoint_names(cloth.kind)
    targets = np.full((N_KEYPOINTS, 2), np.nan, np.float32)
    covered = np.zeros(N_KEYPOINTS, bool)
    for j, name in enumerate(names):
        targets[j] = surface_pixel(keypoint_xy(cloth, name), depth)
        covered[j] = is_covered(cloth, cloth.keypoints[name])
    return targets, covered


def episode_plan(condition: str, shard: int, k: int, rng: np.random.Generator) -> tuple[str, str, tuple, int]:
    """Episode k of a shard of a condition: (task, garment, steps, garment seed), deterministic in
    (rng, shard, k); the task of an open plan is "open". make_shard and DAgger's rollouts
    (training/dagger.py) draw their episodes with it."""
    k = shard * 7 + k
    if condition == "open":
        garment = GARMENT_KINDS[k % len(GARMENT_KINDS)]
        seed = int(rng.integers(0, TEST_SEED_BASE))
        return "open", garment, open_plan(garment, seed, rng), seed
    task = TASK_NAMES[k % len(TASK_NAMES)]
    if condition in ("train", "full"):          # the same plans; kept decides which steps are stored
        plans = training_plans(task)
        steps = plans[int(rng.integers(len(plans)))]
        seed = int(rng.integers(0, TEST_SEED_BASE))
    else:
        steps = TASKS[task].steps
        seed = TEST_SEED_BASE + int(rng.integers(0, TEST_SEED_BASE))
    return task, TASKS[task].garment, steps, seed


def kept(condition: str, sub) -> bool:
    """Whether a condition's data store sub-task `sub`: every step in full and open, the unseen-task
    steps only in UT, the others elsewhere (tasks.py)."""
    if condition in ("full", "open"):
        return True
    return sub.unseen if condition == "UT" else not sub.unseen


def _wording(condition: str) -> str:
    return "unseen" if condition == "UI" else "seen"


def make_shard(condition: str, seed: int, shard: int, n: int, size: int = IMAGE_SIZE,
               noise_m: float = 0.0) -> list[dict]:
    """The demonstrations of one shard: n records from episodes seeded by (seed, condition, shard);
    noise_m the expert's execution noise (episode;
    training demonstrations only: the test splits are the protocol's clean expert states)."""
    noise_m = check_noise(noise_m, condition)
    rng = np.random.default_rng([int(seed), CONDITIONS.index(condition), int(shard)])
    demos: list[dict] = []
    k = 0
    while len(demos) < n:
        task, garment, steps, gseed = episode_plan(condition, shard, k, rng)
        k += 1
        for rec in episode(garment, steps, gseed, size, noise_m):
            sub = rec["sub"]
            if not kept(condition, sub):
                continue
            rec["instruction"] = L.instruction(sub.pick, sub.place, garment, _wording(condition), rng)
            rec.update(task=task, garment=garment, condition=condition, seed=gseed)
            demos.append(rec)
            if len(demos) == n:
                break
    return demos


def _write_shard(args: tuple) -> list[dict]:
    out_dir, condition, seed, shard, n, size, noise_m = args
    return write_shard(out_dir, shard, make_shard(condition, seed, shard, n, size, noise_m))


def write_shard(out_dir: str | os.PathLike, shard: int, demos: list[dict]) -> list[dict]:
    """Write records (make_shard's or any maker's, with the same keys) as shard_<shard>.npz
    (atomically) and return their index rows (the module docstring's "demos" entries)."""
    name = f"shard_{shard:05d}.npz"
    with atomic_path(Path(out_dir) / name) as tmp:
        np.savez_compressed(tmp, rgb=np.stack([d["rgb"] for d in demos]),
                            depth=np.stack([d["depth"] for d in demos]),
                            pick=np.stack([d["pick"] for d in demos]),
                            place=np.stack([d["place"] for d in demos]),
                            keypoints=np.stack([d["keypoints"] for d in demos]),
                            targets=np.stack([d["targets"] for d in demos]),
                            covered=np.stack([d["covered"] for d in demos]))
    return [{"shard": shard, "row": r, "task": d["task"], "garment": d["garment"],
             "step": d["step"], "condition": d["condition"], "instruction": d["instruction"],
             "pick_part": d["sub"].pick, "place_part": d["sub"].place, "seed": d["seed"]}
            for r, d in enumerate(demos)]


def run_shards(make, jobs: list[tuple], workers: int, desc: str, progress: bool) -> list[dict]:
    """make(job) -> index rows for every job, in job order, in `workers` forked processes (one
    process runs them in place); the rows concatenated."""
    records: list[dict] = []
    bar = _progress(len(jobs), desc, progress)
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(workers) as pool:
            for recs in pool.imap(make, jobs):
                records.extend(recs)
                bar.update(1)
    else:
        for job in jobs:
            records.extend(make(job))
            bar.update(1)
    bar.close()
    return records


def write_index(out: Path, size: int, condition: str, seed: int, shards: list[tuple[str, int]],
                records: list[dict], **extra) -> Path:
    """The folder's index.json (the module docstring; written last, atomically); shards: (file, n)
    pairs; extra: more top-level entries (noise_mm, a provenance record)."""
    return write_json(Path(out) / "index.json", {
        "format": FORMAT, "image_size": size, "n": len(records), "condition": condition,
        "seed": seed, **extra, "shards": [{"file": f, "n": k} for f, k in shards],
        "demos": records}, indent=None)


def generate(out_dir: str | os.PathLike, n: int, seed: int = 0, condition: str = "train",
             size: int = IMAGE_SIZE, workers: int = 2, progress: bool = True, noise_mm: float = 0.0) -> Path:
    """Generate n demonstrations of a condition (train | full | open | SI | UI | UT) into out_dir;
    returns it. noise_mm: the expert's execution noise in millimetres (episode's noise_m; training splits only).

    Shards are made in `workers` processes; memory stays flat in n (only the index is kept).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {CONDITIONS}, got {condition!r}")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"the dataset seed must be an integer >= 0, got {seed!r}")
    check_image_size(size)
    if not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    noise_m = check_noise(noise_mm / 1000.0, condition)          # before any folder or worker
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(str(out), condition, seed, s, min(SHARD_SIZE, n - s * SHARD_SIZE), size, noise_m)
            for s in range((n + SHARD_SIZE - 1) // SHARD_SIZE)]
    records = run_shards(_write_shard, jobs, workers, f"demos ({condition})", progress)
    write_index(out, size, condition, seed, [(f"shard_{j[3]:05d}.npz", j[4]) for j in jobs], records,
                **({"noise_mm": float(noise_mm)} if noise_m else {}))
    return out


def _progress(total: int, desc: str, enabled: bool):
    try:
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, disable=not enabled, unit="shard")
    except ImportError:  # pragma: no cover - tqdm is in environment.txt
        class _Null:
            def update(self, k): ...
            def close(self): ...
        return _Null()


def load_index(root: str | os.PathLike) -> dict:
    """Read a demonstration folder's index.json, with clear errors for a missing or damaged one."""
    path = Path(root) / "index.json"
    if not path.is_file():
        raise FileNotFoundError(f"no demonstrations at {root}: {path} is missing "
                                "(make them with: python -m t2f_lite dataset --out DIR --n N)")
    try:
        index = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"damaged index {path}: {exc}") from None
    if index.get("format") != FORMAT:
        raise ValueError(f"{path} is not a t2f_lite demonstration index (format {index.get('format')!r})")
    return index


def load_shard(root: str | os.PathLike, name: str) -> dict:
    """Load one shard's arrays (rgb, depth, pick, place, and keypoints when the shard has them); a
    damaged or truncated shard raises a ValueError naming it."""
    path = Path(root) / name
    try:
        with np.load(path) as z:
            keys = ("rgb", "depth", "pick", "place") + tuple(k for k in ("keypoints", "targets", "covered")
                                                               if k in z.files)
            return {k: z[k] for k in keys}
    except FileNotFoundError:
        raise FileNotFoundError(f"shard {path} is missing") from None
    except (zipfile.BadZipFile, ValueError, KeyError, OSError, EOFError) as exc:
        raise ValueError(f"damaged shard {path}: {type(exc).__name__}: {exc}") from None

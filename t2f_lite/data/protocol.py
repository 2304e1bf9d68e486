"""The evaluation protocol of the paper's section IV (after Deng et al. and the BiFold evaluator).

From the same initial state, the expert runs the task's plan; the policy runs the same plan in
sequence from its own resulting states (no reset to the expert's state between steps). After every
step the policy executed, its cloth is compared with the expert's cloth after that step: MPD, mask
IoU, success = MPD < 0.0125 m. Under seen (SI) and unseen (UI) instructions the steps flagged as
unseen tasks are executed by the expert (from the policy's current state); under unseen tasks (UT)
only the flagged steps are executed by the policy. The step success rate counts only the steps the
policy executed; the whole-episode success (final state within the threshold) is reported beside it,
and so is the paper's count ("sr_paper"): Deng et al.'s and BiFold's evaluators compare the cloth
after every step, the expert-executed ones too, and average over all of them, so an expert step
before any policy step is a free success and one after a policy error inherits it.

The open split ("open", a product figure rather than a benchmark one): held-out open plans
(tasks.open_plan on test seeds: 1 to 4 folds of random pairs of a garment's named parts, each
grasping a part in sight) in the canonical wording the planner writes, every step executed by the
policy; one row per garment.

A policy is a plain function (rgb (H, W, 3) uint8, depth (H, W) float32, instruction str) ->
(pick (u, v), place (u, v)) in pixels. Its pixels become table points through the depth image and the
camera (pixel to 3D, section III-D).
"""
from __future__ import annotations

import math

from typing import Callable

import numpy as np

from t2f_lite.data import language as L
from t2f_lite.data.dataset import TEST_SEED_BASE, surface_pixel
from t2f_lite.data.tasks import TASK_NAMES, SubTask, check_task, open_plan, oracle_action
from t2f_lite.robot.pixel_to_3d import pixel_depth
from t2f_lite.sim.camera import IMAGE_SIZE, project, unproject
from t2f_lite.sim.cloth import Cloth, copy_cloth, make_garment, pick_place
from t2f_lite.sim.garments import GARMENT_KINDS, check_kind
from t2f_lite.sim.metrics import SUCCESS_MPD_M, mask_iou, mpd
from t2f_lite.sim.rendering import cloth_mask, depth_mask, render

Policy = Callable[[np.ndarray, np.ndarray, str], tuple]
CONDITIONS = ("SI", "UI", "UT", "open")     # the index seeds each row's generator: append only
BENCHMARK_CONDITIONS = ("SI", "UI", "UT")
EVAL_SEED_BASE = TEST_SEED_BASE + 500_000  # episodes of the protocol: test seeds, apart from demos


def pixels_to_table(uv, depth: np.ndarray) -> np.ndarray:
    """A pixel (u, v) and the depth image -> the table point (x, y) under it (section III-D)."""
    uv, d = pixel_depth(uv, depth, "a policy")
    return unproject(uv[None], np.array([d]), depth.shape[0])[0, :2]


def oracle_policy(get_state: Callable[[], Cloth]) -> Policy:
    """The expert as a pixel policy (it reads the cloth state, so it must score 100 %).

    It parses the instruction in any wording (language.parse_instruction), finds the parts'
    particles and returns their pixels.
    """
    def policy(rgb: np.ndarray, depth: np.ndarray, instruction: str) -> tuple:
        cloth = get_state()
        pick_part, place_part = L.parse_instruction(instruction, cloth.kind)
        pick, place = oracle_action(cloth, SubTask(pick_part, place_part))
        h = cloth.height[cloth.keypoints[pick_part]]
        pick_px = project(np.array([[pick[0], pick[1], h]]), depth.shape[0])[0][0]
        return pick_px, surface_pixel(place, depth)
    return policy


def noisy_oracle_policy(sigma_px: float, seed: int = 0) -> Callable:
    """The expert with Gaussian pixel noise: its pick and place pixels each moved by N(0, sigma_px^2)
    on both coordinates (a stateful factory for evaluate). How far from 100 % it falls shows how
    many pixels of error a split's success test forgives (docs/experiments.md)."""
    if not (np.isfinite(sigma_px) and sigma_px >= 0):
        raise ValueError(f"the noise must be a finite number of pixels >= 0, got {sigma_px!r}")
    rng = np.random.default_rng(seed)

    def factory(get_state: Callable[[], Cloth]) -> Policy:
        expert = oracle_policy(get_state)

        def policy(rgb: np.ndarray, depth: np.ndarray, instruction: str) -> tuple:
            pick, place = expert(rgb, depth, instruction)
            return (tuple(np.asarray(pick, float) + rng.normal(0.0, sigma_px, 2)),
                    tuple(np.asarray(place, float) + rng.normal(0.0, sigma_px, 2)))
        return policy
    return stateful(factory)


def random_policy(seed: int = 0) -> Policy:
    """The floor: a pick and a place pixel drawn uniformly from the cloth's pixels."""
    rng = np.random.default_rng(seed)

    def policy(rgb: np.ndarray, depth: np.ndarray, instruction: str) -> tuple:
        vs, us = np.nonzero(depth_mask(depth))
        if len(us) == 0:
            c = (depth.shape[0] - 1) / 2
            return (c, c), (c, c)
        i, j = rng.integers(len(us), size=2)
        return (float(us[i]), float(vs[i])), (float(us[j]), float(vs[j]))
    return policy


def run_episode(policy_factory, task: str, condition: str, seed: int, rng: np.random.Generator,
                size: int = IMAGE_SIZE, garment: str | None = None) -> dict:
    """One episode of the protocol: the expert's run, the policy's run, a comparison after every
    step (each step's "by" says who executed it). task: one of TASK_NAMES, or "open" with `garment`
    for an open plan drawn with `rng` (condition "open")."""
    if condition == "open":
        steps = open_plan(check_kind(garment), seed, rng)
    else:
        t = check_task(task)
        garment, steps = t.garment, t.steps
    start = make_garment(garment, seed)
    expert = copy_cloth(start)
    mine = copy_cloth(start)
    policy = policy_factory(lambda: mine)
    records = []
    for i, sub in enumerate(steps):
        pick, place = oracle_action(expert, sub)
        pick_place(expert, pick, place)
        by_policy = condition == "open" or (sub.unseen if condition == "UT" else not sub.unseen)
        rec = {"step": i, "by": "policy" if by_policy else "expert"}
        if by_policy:
            text = (L.instruction(sub.pick, sub.place, garment) if condition == "open" else
                    L.instruction(sub.pick, sub.place, garment, "unseen" if condition == "UI" else "seen", rng))
            rgb, depth = render(mine, size)
            pick_px, place_px = policy(rgb, depth, text)
            pick_place(mine, pixels_to_table(pick_px, depth), pixels_to_table(place_px, depth))
            rec["instruction"] = text
        else:  # the expert acts on the policy's own state
            p, q = oracle_action(mine, sub)
            pick_place(mine, p, q)
        d = mpd(mine.pos, expert.pos)
        rec.update(mpd=d, iou=mask_iou(cloth_mask(mine, size), cloth_mask(expert, size)),
                   success=d < SUCCESS_MPD_M)
        records.append(rec)
    final = mpd(mine.pos, expert.pos)
    return {"task": task, "garment": garment, "condition": condition, "seed": seed,
            "plan": [[sub.pick, sub.place] for sub in steps],
            "steps": [r for r in records if r["by"] == "policy"], "all_steps": records,
            "final_mpd": final, "episode_success": final < SUCCESS_MPD_M}


def wilson_interval(successes: int, n: float, z: float = 1.96) -> list[float]:
    """The Wilson score interval [lo, hi] (percent) of a success rate from `successes` of `n`
    trials (95 % for z = 1.96): centre (p + z^2 / 2n) / (1 + z^2 / n), half-width
    z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n). It stays inside [0, 100] and is not empty
    at 0 or n successes, where the normal interval is. n may be an effective count (average_cell)."""
    if n <= 0:
        return [float("nan"), float("nan")]
    p = successes / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return [100.0 * max(0.0, centre - half), 100.0 * min(1.0, centre + half)]


def summarise(episodes: list[dict]) -> dict:
    """A cell {"sr", "sr_ci", "n_steps", "sr_first", "mpd", "miou", "episode_sr", "sr_paper",
    "episodes"}: sr, mpd and miou over the steps the policy executed (our strict count; percent,
    metres, percent), sr_ci the Wilson 95 % interval of sr (percent) over those n_steps steps,
    sr_first the success of each episode's first policy step (percent: what one step does from a
    state the expert made), episode_sr over the final states, sr_paper over every step, the
    expert's too (the paper's count)."""
    steps = [s for e in episodes for s in e["steps"]]
    every = [s for e in episodes for s in e["all_steps"]]
    if not steps:
        nan = float("nan")
        return {"sr": nan, "sr_ci": [nan, nan], "n_steps": 0, "sr_first": nan, "mpd": nan, "miou": nan,
                "episode_sr": nan, "sr_paper": nan, "episodes": len(episodes)}
    wins = int(sum(s["success"] for s in steps))
    firsts = [e["steps"][0]["success"] for e in episodes if e["steps"]]
    return {"sr": 100.0 * wins / len(steps), "sr_ci": wilson_interval(wins, len(steps)), "n_steps": len(steps),
            "sr_first": 100.0 * float(np.mean(firsts)),
            "mpd": float(np.mean([s["mpd"] for s in steps])),
            "miou": 100.0 * float(np.mean([s["iou"] for s in steps])),
            "episode_sr": 100.0 * float(np.mean([e["episode_success"] for e in episodes])),
            "sr_paper": 100.0 * float(np.mean([s["success"] for s in every])), "episodes": len(episodes)}


def average_cell(cells: list[dict]) -> dict:
    """The "avg" cell of a condition: every figure the mean over its rows (the paper's average of
    the tasks), n_steps and episodes summed, and sr_ci the Wilson interval of the mean at the
    effective count n_eff = R^2 / sum_i(1 / n_i) of R rows of n_i steps (the mean of R equally
    weighted rates has the variance of one rate measured on n_eff trials)."""
    keys = [k for k in cells[0] if k not in ("sr_ci", "n_steps", "episodes")]
    out = {k: float(np.mean([c[k] for c in cells])) for k in keys}
    out["n_steps"] = int(sum(c["n_steps"] for c in cells))
    out["episodes"] = int(sum(c["episodes"] for c in cells))
    if all(c["n_steps"] > 0 for c in cells):
        n_eff = len(cells) ** 2 / sum(1.0 / c["n_steps"] for c in cells)
        out["sr_ci"] = wilson_interval(out["sr"] / 100.0 * n_eff, n_eff)
    else:
        out["sr_ci"] = [float("nan"), float("nan")]
    return out


def evaluate(policy, episodes: int = 10, seed: int = 0, conditions: tuple = BENCHMARK_CONDITIONS,
             tasks: tuple | None = None, progress: bool = False, return_episodes: bool = False) -> dict:
    """Score a policy: {"SI": {"DSF": cell, ..., "avg": cell}, "UI": ..., "UT": ..., "open":
    {"towel": cell, "tshirt": cell, "trousers": cell, "avg": cell}} for the conditions asked
    (cells: summarise; `tasks` selects the rows of SI / UI / UT).

    policy: a plain function (rgb, depth, instruction) -> (pick, place) pixels, or a factory
    taking a state getter (oracle_policy). Episode k of a row uses garment seed
    EVAL_SEED_BASE + 1000 * seed + k (test seeds, disjoint from all training seeds).
    """
    tasks = TASK_NAMES if tasks is None else tuple(check_task(t).name for t in tasks)
    if not tasks or not conditions:
        raise ValueError(f"evaluate needs at least one task and one condition (tasks: "
                         f"{', '.join(TASK_NAMES)}; conditions: {', '.join(CONDITIONS)}), got "
                         f"tasks={list(tasks)} conditions={list(conditions)}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"the evaluation seed must be an integer >= 0, got {seed!r}")
    for c in conditions:
        if c not in CONDITIONS:
            raise ValueError(f"unknown condition {c!r}; allowed: {', '.join(CONDITIONS)}")
    if not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    factory = policy if getattr(policy, "needs_state", False) else (lambda get_state: policy)
    table: dict = {}
    all_eps = []
    total = sum(len(GARMENT_KINDS if c == "open" else tasks) for c in conditions) * episodes
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=total, desc="episodes", unit="ep")
    for c in conditions:
        table[c] = {}
        rows = GARMENT_KINDS if c == "open" else tasks
        for row in rows:
            index = (GARMENT_KINDS if c == "open" else TASK_NAMES).index(row)
            rng = np.random.default_rng([seed, CONDITIONS.index(c), index])
            task, garment = ("open", row) if c == "open" else (row, None)
            eps = []
            for k in range(episodes):
                eps.append(run_episode(factory, task, c, EVAL_SEED_BASE + 1000 * seed + k, rng, garment=garment))
                if bar is not None:
                    bar.update(1)
            table[c][row] = summarise(eps)
            all_eps.extend(eps)
        table[c]["avg"] = average_cell([table[c][r] for r in rows])
    if bar is not None:
        bar.close()
    if return_episodes:
        return {"table": table, "episodes": all_eps}
    return table


def stateful(factory: Callable) -> Callable:
    """Mark a policy factory (get_state -> policy) for evaluate()."""
    factory.needs_state = True
    return factory


def sr_text(cell: dict) -> str:
    """A cell's step success with its Wilson 95 % interval: "96.4 [93.9, 98.0]"."""
    lo, hi = cell["sr_ci"]
    return f"{cell['sr']:.1f} [{lo:.1f}, {hi:.1f}]"


def markdown(table: dict) -> str:
    """The paper's table I layout: rows SI / UI / UT, per task SR [Wilson 95 % interval], MPD (mm)
    and MIoU, the averages in our count and in the paper's; an open split gets a table of its own
    (rows: garments)."""
    out = []
    for kind in ([c for c in table if c != "open"], [c for c in table if c == "open"]):
        if not kind:
            continue
        cols = [t for t in table[kind[0]] if t != "avg"]
        head = "| Condition | " + " | ".join(f"{t} SR | {t} MPD (mm) | {t} MIoU" for t in cols)
        head += " | Avg SR | Avg episode SR | Avg SR (paper's count) |"
        rows = [head, "|" + "---|" * (1 + 3 * len(cols) + 3)]
        for c in kind:
            cells = table[c]
            parts = [f"{sr_text(cells[t])} | {1000 * cells[t]['mpd']:.1f} | {cells[t]['miou']:.1f}" for t in cols]
            rows.append(f"| {c} | " + " | ".join(parts) + f" | {sr_text(cells['avg'])} | "
                        f"{cells['avg']['episode_sr']:.1f} | {cells['avg']['sr_paper']:.1f} |")
        out.append("\n".join(rows))
    return "\n\n".join(out)



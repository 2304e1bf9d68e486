"""Benchmark of the main command (the demo, algorithm 1 end to end):
`python -m t2f_lite bench demo [--fast] [--seeds A-B | S,S,...] [--checkpoint full|benchmark|PATH]`.

For each of the five tasks, its listed command (pipeline.DEMO_COMMANDS, the first seen phrasing)
and one other phrasing (pipeline.OTHER_COMMANDS, the second), and seeds 0..9 (fast: 0..1; --seeds
10-19 or --seeds 0,3,5 for others), run algorithm 1 end to end with the full checkpoint (or
--checkpoint) and write the episode folder (strip, WebM video, meshcat HTML, URScript, JSON) to a temporary
directory, as `python -m t2f_lite demo` does. Measured per run: elapsed_s (wall clock inside this
process: run + write_episode); the checkpoint is loaded once per process and its loading time
(load_s) is added to the first run's elapsed_s, as a fresh `demo` process would pay it. Interpreter
start-up and imports are not included. Episode success is against the expert executing the same
plan from the same initial state; "successes" counts them per phrasing over the five tasks.
"""
from __future__ import annotations

import tempfile
import time

import numpy as np

from t2f_lite.perception.model import DEFAULT_CHECKPOINT, cached_model
from t2f_lite.system import pipeline
from t2f_lite.system.episode_files import write_episode


def run(fast: bool = False, seeds: tuple | None = None, policy=None, checkpoint: str | None = None) -> dict:
    """The figures as a dict: per task and phrasing elapsed_s (mean, max), success rate and median
    final MPD; the success table per task, phrasing and seed; the successes per phrasing;
    tasks_with_success_majority (success on more than half the seeds with the listed command).
    checkpoint: "full" (None), "benchmark" or a path; policy: run the pipeline with this policy
    instead (pipeline.make_predictor), no checkpoint."""
    seeds = tuple(range(2 if fast else 10)) if seeds is None else tuple(seeds)
    if policy is not None and checkpoint is not None:
        raise ValueError("give a policy or a checkpoint, not both")
    t = time.perf_counter()
    if policy is None:
        cached_model(checkpoint)
    load_s = time.perf_counter() - t
    phrasings = {"listed": pipeline.DEMO_COMMANDS, "other": pipeline.OTHER_COMMANDS}
    per_task: dict = {task: {} for task in pipeline.DEMO_COMMANDS}
    table: dict = {task: {} for task in pipeline.DEMO_COMMANDS}
    first = True
    with tempfile.TemporaryDirectory() as tmp:
        for which, commands in phrasings.items():
            for task, command in commands.items():
                times, succ, mpds = [], [], []
                for s in seeds:
                    t = time.perf_counter()
                    ep = pipeline.run(command, seed=s, policy=policy, model=checkpoint)
                    write_episode(ep, f"{tmp}/{task}_{which}_{s}")
                    dt = time.perf_counter() - t + (load_s if first else 0.0)
                    first = False
                    times.append(dt)
                    succ.append(bool(ep.success))
                    mpds.append(1000 * ep.metrics["final_mpd_m"])
                table[task][which] = {str(s): ok for s, ok in zip(seeds, succ)}
                per_task[task][which] = {"command": command, "plan_task": ep.task,
                                         "elapsed_s_mean": round(float(np.mean(times)), 3),
                                         "elapsed_s_max": round(float(np.max(times)), 3),
                                         "success_rate": float(np.mean(succ)),
                                         "final_mpd_mm_median": round(float(np.median(mpds)), 2)}
    majority = [t for t, row in table.items() if sum(row["listed"].values()) > len(seeds) / 2]
    name = str(policy) if policy is not None else f"model ({checkpoint or DEFAULT_CHECKPOINT})"
    return {"bench": "demo", "policy": name,
            "seeds": list(seeds), "load_s": round(load_s, 3),
            "timing_note": "elapsed_s is in-process wall time of run + write_episode; checkpoint "
                           "loading (load_s) counted once, in the first run",
            "per_task": per_task, "success_table": table,
            "successes": {which: {"total": sum(sum(table[t][which].values()) for t in table),
                                  "of": len(seeds) * len(table),
                                  "per_task": {t: sum(table[t][which].values()) for t in table}}
                          for which in phrasings},
            "tasks_with_success_majority": len(majority), "tasks_with_success_majority_names": majority,
            "max_elapsed_s": max(v["elapsed_s_max"] for row in per_task.values() for v in row.values())}

"""The CPU thread policy: training that slows gracefully, not 20-fold, when another process shares
the CPU (docs/experiments.md, "Training beside a busy core").

- OpenMP wait policy. torch's OpenMP threads spin while they wait for each other by default. When
  another process holds one of a 2-core laptop's cores, a spinning thread burns whole time slices
  waiting for a peer that is not running, and a training step takes 20 times longer. PASSIVE makes
  a waiting thread sleep instead. The OpenMP runtime reads OMP_WAIT_POLICY once, when torch loads
  it, so `apply_thread_policy` must run before the first `import torch`: `import t2f_lite` (and so
  `python -m t2f_lite`, a notebook's first import and the dataset's forked workers) calls it. A
  value the user has set is kept. Imported after torch, it cannot change the policy any more
  (`thread_policy` says which policy is in force).
- Thread count. `default_threads`: the cores this process may run on (os.sched_getaffinity, which
  a container's or `taskset`'s limit lowers), capped at MAX_THREADS; T2F_THREADS (set by
  `python -m t2f_lite --threads N`) overrides it.

This module imports only the standard library, so importing it never starts torch.
"""
from __future__ import annotations

import os
import sys

MAX_THREADS = 2          # a training step of batch 16 gains little past two threads (bench train)
POLICY = "PASSIVE"


def apply_thread_policy() -> str:
    """Set OMP_WAIT_POLICY to PASSIVE unless it is set already; returns the value in force for an
    OpenMP runtime loaded from now on."""
    return os.environ.setdefault("OMP_WAIT_POLICY", POLICY)


def thread_policy() -> dict:
    """{"omp_wait_policy": the environment's value, "applied": False when torch was imported before
    t2f_lite set it (the OpenMP runtime then kept its own default, ACTIVE spinning)}."""
    value = os.environ.get("OMP_WAIT_POLICY", "")
    return {"omp_wait_policy": value, "applied": bool(value) and not _torch_before_policy}


def usable_cores() -> int:
    """The number of cores this process may run on (its affinity mask; os.cpu_count where the
    platform has no sched_getaffinity)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):          # macOS, Windows
        return max(1, os.cpu_count() or 1)


def default_threads() -> int:
    """The torch threads of a training or benchmark command: T2F_THREADS if set (an integer >= 1,
    else a ValueError), otherwise usable_cores() capped at MAX_THREADS."""
    text = os.environ.get("T2F_THREADS")
    if text is None:
        return min(MAX_THREADS, usable_cores())
    if not text.strip().isdigit() or int(text) < 1:
        raise ValueError(f"T2F_THREADS (python -m t2f_lite --threads N) must be an integer >= 1, got {text!r}")
    return int(text)


_torch_before_policy = "torch" in sys.modules and "OMP_WAIT_POLICY" not in os.environ

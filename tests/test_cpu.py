"""The CPU thread policy (cpu.py): OpenMP's waiting threads sleep, the thread count follows the
cores this process may use, and bench train's busy processes end."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from t2f_lite import cpu
from t2f_lite.bench import train as bench_train


def _fresh(code: str, env: dict) -> str:
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_import_sets_the_passive_wait_policy_before_torch():
    """`import t2f_lite` sets OMP_WAIT_POLICY=PASSIVE before torch is loaded; a value the user set is kept."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    code = ("import sys, os, t2f_lite; from t2f_lite import cpu; "
            "print(os.environ['OMP_WAIT_POLICY'], 'torch' in sys.modules, cpu.thread_policy()['applied'])")
    assert _fresh(code, env) == "PASSIVE False True"
    assert _fresh(code, {**env, "OMP_WAIT_POLICY": "ACTIVE"}) == "ACTIVE False True"
    late = "import torch, os, t2f_lite; from t2f_lite import cpu; print(cpu.thread_policy()['applied'])"
    assert _fresh(late, env) == "False"          # torch first: the runtime kept its own default


def test_the_command_line_and_forked_workers_inherit_the_policy():
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    code = ("import multiprocessing as mp, os\nimport t2f_lite\n"
            "def f(_): return os.environ.get('OMP_WAIT_POLICY')\n"
            "with mp.get_context('fork').Pool(1) as p: print(p.map(f, [0])[0])")
    assert _fresh(code, env) == "PASSIVE"


def test_default_threads_follow_the_affinity_mask(monkeypatch):
    monkeypatch.delenv("T2F_THREADS", raising=False)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert cpu.usable_cores() == 1 and cpu.default_threads() == 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(16)), raising=False)
    assert cpu.default_threads() == cpu.MAX_THREADS == 2
    monkeypatch.setenv("T2F_THREADS", "4")
    assert cpu.default_threads() == 4                 # --threads says otherwise
    monkeypatch.setenv("T2F_THREADS", "0")
    with pytest.raises(ValueError, match="must be an integer >= 1, got '0'"):
        cpu.default_threads()


def test_busy_processes_run_and_stop():
    procs = bench_train.busy_processes(2, limit_s=60)
    try:
        assert all(p.poll() is None for p in procs)
    finally:
        bench_train.stop_busy(procs)
    assert all(p.poll() is not None for p in procs)
    ended = bench_train.busy_processes(1, limit_s=0.2)[0]
    assert ended.wait(timeout=30) == 0            # bounded in time: it ends by itself


@pytest.mark.parametrize("busy", [-1, 9, 1.5, True])
def test_bench_train_refuses_a_bad_busy_count(busy):
    with pytest.raises(ValueError, match="--busy takes the number of busy processes, 0 to 8"):
        bench_train.run(fast=True, busy=busy)

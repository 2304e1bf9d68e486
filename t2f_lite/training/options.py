"""What every training run of section III-E shares: the checks of its numeric options, its progress
bar, the float32 denormal flush of the training loop (train.run, pretrain.run, ablate), and the
`--device` option of train, evaluate, demo and bench model (resolve_device)."""
from __future__ import annotations

import contextlib
import resource
import sys

import numpy as np
import torch
from tqdm import tqdm


def progress_bar(total: int | None, desc: str, enabled: bool = True, initial: int = 0):
    """A tqdm bar (steps)."""
    return tqdm(total=total, desc=desc, disable=not enabled, initial=initial, unit="step",
                mininterval=2.0)


@contextlib.contextmanager
def flushed_denormals():
    """Float32 denormals flushed to zero inside the block or the decorated call (run), restored to
    off after it: a strong prior drives logits below -87, where sigmoid and its gradient are
    denormals, which a CPU computes about 2x slower; the difference is below 1e-38."""
    on = torch.set_flush_denormal(True)
    try:
        yield
    finally:
        if on:
            torch.set_flush_denormal(False)


def check_run_options(*, steps: int = 1, batch: int = 1, lr: float = 0.0, save_every: int = 1,
                      threads: int = 1, seed: int = 0) -> None:
    """The numeric options of a training or pretraining run (train.run, pretrain.run, ablate),
    checked before any work: steps, batch, save_every, threads integers >= 1, lr finite >= 0, seed an
    integer >= 0. A ValueError names the option."""
    for name, v in (("steps", steps), ("batch", batch), ("save-every", save_every), ("threads", threads)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    if not (isinstance(lr, (int, float)) and np.isfinite(lr) and lr >= 0):
        raise ValueError(f"lr must be a finite number >= 0, got {lr!r}")
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")


DEVICES = ("auto", "cpu", "cuda")


def resolve_device(device: str = "cpu") -> torch.device:
    """The torch device of a `--device` option: "cpu", "cuda", or "auto" (cuda when torch sees a
    CUDA device, else cpu). "cuda" on a machine without one, or any other name, raises a ValueError
    that says what is available."""
    if device not in DEVICES:
        raise ValueError(f"device must be one of {', '.join(DEVICES)}, got {device!r}")
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: this torch sees no CUDA device (torch.cuda.is_available() is False; "
                         f"torch {torch.__version__}); use --device cpu or auto")
    return torch.device(device)


def peak_rss_mb() -> float:
    """This process's peak resident memory so far, in MB (getrusage's ru_maxrss: KiB on Linux,
    bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 * 1024) if sys.platform == "darwin" else peak / 1024



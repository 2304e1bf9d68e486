"""Atomic file writing: nothing is ever written half.

Every file t2f_lite writes (images, videos, shards, indexes, checkpoints, HTML) goes to a temporary
name in the same folder and is renamed into place, so a crash leaves either the old file or the new one.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success rename it onto `path`, on error delete it.

    `suffix` keeps the extension some writers need (cv2.imwrite, np.savez pick the format by it).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix or ".tmp",
                               dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield tmp
        if tmp.exists():
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file ordinary permissions
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write bytes atomically; returns the final path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 text atomically; returns the final path."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj: Any, indent: int | None = 2) -> Path:
    """Write an object as JSON atomically; returns the final path."""
    return write_text(path, json.dumps(obj, indent=indent) + "\n")


def save_torch(path: str | os.PathLike, obj: Any) -> Path:
    """torch.save atomically (state dicts and plain containers, loadable with weights_only=True)."""
    import torch

    with atomic_path(path) as tmp:
        torch.save(obj, tmp)
    return Path(path)


def load_torch(path: str | os.PathLike) -> Any:
    """torch.load(..., weights_only=True) with a clear error naming a missing or damaged file."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # damaged, truncated, or not a weights-only checkpoint
        # torch's unpickling message advises weights_only=False, which t2f_lite never does: not quoted
        why = "it is not a weights-only torch file" if "Weights only load failed" in str(exc) \
            else f"{type(exc).__name__}: {str(exc).strip()[:160]}"
        raise ValueError(f"checkpoint {path} is damaged or not a t2f_lite checkpoint ({why})") from None


def sha256(data: bytes | str | os.PathLike) -> str:
    """The SHA-256 of bytes or of a file (read in 1 MiB blocks): what a shipped file or a
    checkpoint is checked or recorded by."""
    h = hashlib.sha256()
    if isinstance(data, (bytes, bytearray, memoryview)):
        h.update(data)
        return h.hexdigest()
    with open(data, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()

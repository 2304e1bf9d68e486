"""Expert demonstrations for training (paper section III-E, eq. 13): dataset.py folders read
without holding their images in memory, or records made on the fly (notebooks, tests).

A demonstrations dictionary ("demos") holds "rgb" (N, H, W, 3) uint8 and "depth" (N, H, W) float32
image rows, numpy arrays "pick", "place" (N, 2) float32 pixels and "keypoints" (N, N_KEYPOINTS, 2)
float32 (with "targets" (N, N_KEYPOINTS, 2) float32 and "covered" (N, N_KEYPOINTS) bool where
stored: dataset.keypoint_targets), and lists "garment", "pick_part", "place_part", "instruction",
"task", "condition" (one per demonstration).

Memory: a folder's images are held row by row compressed (PackedRows: zlib, unpacked when a batch
asks for them), never as one raw array: 24,000 demonstrations are 8.4 GB of raw images and about
0.1 GB packed. Several folders are joined without a copy (concat_demos joins the rows). Records
made in memory keep numpy arrays; every consumer indexes both the same way (rows[idx], rows[a:b],
len(rows)).
"""
from __future__ import annotations

import os
import zlib
from pathlib import Path

import numpy as np

from t2f_lite.data.dataset import generate, load_index, load_shard

IMAGE_KEYS = ("rgb", "depth")                    # packed row by row (PackedRows)
ARRAY_KEYS = ("pick", "place", "keypoints")      # small: held in memory
OPTIONAL_KEYS = ("targets", "covered")           # every keypoint's place pixel and cover flag (when stored)
LIST_KEYS = ("garment", "pick_part", "place_part", "instruction", "task", "condition")


class PackedRows:
    """Rows of an image array kept zlib-compressed in memory, unpacked when a batch asks for them.

    rows[i] -> (...) array, rows[idx] (an integer array) -> (len(idx), ...), rows[a:b] -> those rows;
    len(rows), rows.shape, rows.dtype as for an array; `np.asarray(rows)` unpacks every row. The
    simulator's images are flat colours and a flat table, so a 224-px RGB-D row of 350 KB packs to
    a few KB (zlib level 1) and unpacks in well under a millisecond.
    """

    def __init__(self, rows: list[bytes], row_shape: tuple, dtype) -> None:
        self.rows = rows
        self.row_shape = tuple(row_shape)
        self.dtype = np.dtype(dtype)

    @classmethod
    def pack(cls, array: np.ndarray) -> "PackedRows":
        """PackedRows of the rows of array (N, ...)."""
        a = np.ascontiguousarray(array)
        return cls([zlib.compress(r.tobytes(), 1) for r in a], a.shape[1:], a.dtype)

    def __len__(self) -> int:
        return len(self.rows)

    @property
    def shape(self) -> tuple:
        return (len(self), *self.row_shape)

    @property
    def nbytes_packed(self) -> int:
        return sum(len(r) for r in self.rows)

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            return self._unpack(self.rows[key])
        idx = np.arange(len(self))[key] if isinstance(key, slice) else np.asarray(key)
        if idx.ndim != 1 or (idx.size and idx.dtype.kind not in "iu"):
            raise IndexError(f"PackedRows takes an int, a slice or a 1-D integer array, got {idx.dtype} "
                             f"{idx.shape}")
        out = np.empty((len(idx), *self.row_shape), self.dtype)
        for j, i in enumerate(idx):
            out[j] = self._unpack(self.rows[i])
        return out

    def __array__(self, dtype=None, copy=None):
        out = self[:]
        return out if dtype is None else out.astype(dtype)

    def _unpack(self, row: bytes) -> np.ndarray:
        return np.frombuffer(zlib.decompress(row), self.dtype).reshape(self.row_shape)


def ensure_demos(data: str | None, n: int, seed: int, condition: str = "train") -> Path:
    """The demonstrations folder: `data` if given (it must exist), else generated once into
    runs/demos_<condition>_<n>_<seed>."""
    if data is not None:
        load_index(data)              # a clear error if it is missing or damaged
        return Path(data)
    root = Path("runs") / f"demos_{condition}_{n}_{seed}"
    if not (root / "index.json").is_file():
        generate(root, n, seed, condition)
    return root


def load_demos(root: str | os.PathLike, max_n: int | None = None) -> dict:
    """A folder's demonstrations (the module docstring): the images as PackedRows, filled shard by
    shard (one shard unpacked at a time), pick / place / keypoints as arrays, the index's lists.
    max_n keeps the first max_n demonstrations."""
    if max_n is not None and (not isinstance(max_n, (int, np.integer)) or max_n < 1):
        raise ValueError(f"max-demos must be an integer >= 1, got {max_n!r}")
    index = load_index(root)
    k = int(index["n"]) if max_n is None else min(int(max_n), int(index["n"]))
    parts: dict = {key: [] for key in IMAGE_KEYS + ARRAY_KEYS + OPTIONAL_KEYS}
    count = 0
    for s in index["shards"]:
        if count >= k:
            break
        arr = load_shard(root, s["file"])
        if "keypoints" not in arr:
            raise ValueError(f"{root}: shard {s['file']} has no keypoint pixels; regenerate the folder with "
                             "`python -m t2f_lite dataset`")
        m = min(len(arr["rgb"]), k - count)
        for key in IMAGE_KEYS:
            parts[key].append(PackedRows.pack(arr[key][:m]))
        for key in ARRAY_KEYS:
            parts[key].append(arr[key][:m].astype(np.float32))
        for key in OPTIONAL_KEYS:
            parts[key].append(arr[key][:m] if key in arr else None)
        count += m
    if count != k:
        raise ValueError(f"{root}: the shards hold {count} demonstrations, the index promises {k}")
    out = {key: join_rows(parts[key]) for key in IMAGE_KEYS}
    out.update({key: np.concatenate(parts[key]) for key in ARRAY_KEYS})
    out.update({key: np.concatenate(parts[key]) for key in OPTIONAL_KEYS
                if parts[key] and all(v is not None for v in parts[key])})
    demos = index["demos"][:k]
    for key in LIST_KEYS:
        out[key] = [d[key] for d in demos]
    return out


def join_rows(parts: list[PackedRows]) -> PackedRows:
    """One PackedRows of several (their rows shared, not copied)."""
    if len({(p.row_shape, p.dtype) for p in parts}) != 1:
        raise ValueError("join_rows: the parts' rows differ in shape or dtype")
    return PackedRows([r for p in parts for r in p.rows], parts[0].row_shape, parts[0].dtype)


def load_folders(folders: list[str] | None, n: int, seed: int, max_n: int | None = None) -> tuple[dict, list[Path]]:
    """`--data DIR [DIR ...]` of train and pretrain: each folder checked (or, with none given, one
    generated: ensure_demos), loaded (load_demos) and joined (concat_demos). Returns the
    demonstrations and the folders."""
    roots = [ensure_demos(d, n, seed) for d in (folders or [None])]
    return concat_demos([load_demos(r, max_n) for r in roots]), roots


def concat_demos(parts: list[dict]) -> dict:
    """One demonstrations dictionary of several (e.g. clean and noisy demonstrations, `train --data
    A B`): PackedRows joined (no image is copied), arrays concatenated,
    lists joined. One part is returned as it is."""
    if not parts:
        raise ValueError("concat_demos needs at least one set of demonstrations")
    if len(parts) == 1:
        return parts[0]
    out = {}
    for k in [k for k in parts[0] if all(k in p for p in parts)]:      # a key not every part has is dropped
        vals = [p[k] for p in parts]
        if all(isinstance(v, PackedRows) for v in vals):
            out[k] = join_rows(vals)
        elif isinstance(vals[0], (np.ndarray, PackedRows)):
            out[k] = np.concatenate([np.asarray(v) for v in vals])
        else:
            out[k] = [x for v in vals for x in v]
    return out


def demos_from_records(records: list[dict]) -> dict:
    """The demonstrations dictionary of in-memory records (dataset.make_shard / dataset.episode
    with the sub-task and metadata filled in), numpy arrays throughout: for notebooks and tests
    that make a few demonstrations."""
    out = {"rgb": np.stack([r["rgb"] for r in records]), "depth": np.stack([r["depth"] for r in records])}
    for key in ARRAY_KEYS:
        out[key] = np.stack([r[key] for r in records]).astype(np.float32)
    for key in OPTIONAL_KEYS:
        if all(key in r for r in records):
            out[key] = np.stack([r[key] for r in records])
    out["pick_part"] = [r["sub"].pick for r in records]
    out["place_part"] = [r["sub"].place for r in records]
    for key in ("garment", "instruction", "task", "condition"):
        out[key] = [r[key] for r in records]
    return out

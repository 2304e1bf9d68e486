"""`python -m t2f_lite dataset`: generate expert demonstrations (data/dataset.py)."""
from __future__ import annotations

import argparse

from t2f_lite.data.dataset import CONDITIONS, generate
from t2f_lite.sim.camera import IMAGE_SIZE


def main(argv: list[str]) -> int:
    """`python -m t2f_lite dataset --out DIR --n N --seed S [--condition train|full|open|SI|UI|UT]
    [--noise-mm MM]`: train is the benchmark checkpoint's data, full and open the full checkpoint's
    (every task step with the unseen-task combinations; open plans over the garments' named parts),
    SI / UI / UT the test splits."""
    ap = argparse.ArgumentParser(prog="python -m t2f_lite dataset", description=main.__doc__)
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--n", type=int, required=True, help="number of demonstrations")
    ap.add_argument("--seed", type=int, default=0, help="seed of the garments and plans (default 0)")
    ap.add_argument("--condition", default="train", choices=CONDITIONS,
                    help="train (default), full, open, or a test split SI / UI / UT (data/dataset.py)")
    ap.add_argument("--size", type=int, default=IMAGE_SIZE, help="image side in pixels (default %(default)s)")
    ap.add_argument("--workers", type=int, default=2, help="processes making shards (default %(default)s)")
    ap.add_argument("--noise-mm", type=float, default=0.0,
                    help="the expert's execution noise in mm, the clean action kept as the label (training "
                         "splits only; default 0)")
    a = ap.parse_args(argv)
    try:
        out = generate(a.out, a.n, a.seed, a.condition, a.size, a.workers, noise_mm=a.noise_mm)
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    print(f"wrote {a.n} {a.condition} demonstrations to {out}")
    return 0

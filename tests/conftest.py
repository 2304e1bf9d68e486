"""Shared test settings: one torch thread per test process (the suite runs as `pytest -n 2` on a
2-core machine; two threads per worker would make four threads for two cores)."""
import torch

torch.set_num_threads(1)

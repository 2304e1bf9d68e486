"""Exercise 6: pixel to 3D with extrinsics. Replace each `raise NotImplementedError`."""
import numpy as np


def pixel_to_camera(u: np.ndarray, v: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Pixels (N,), (N,) with depths (N,) -> camera-frame points (N, 3)."""
    raise NotImplementedError


def transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply the 4x4 transform T_a_b to points (N, 3) in frame b; returns (N, 3) in frame a."""
    raise NotImplementedError


def pixel_to_base(u: np.ndarray, v: np.ndarray, depth: np.ndarray, K: np.ndarray,
                  T_world_camera: np.ndarray, T_world_base: np.ndarray) -> np.ndarray:
    """Pixels + depth -> points (N, 3) in the robot base frame."""
    raise NotImplementedError

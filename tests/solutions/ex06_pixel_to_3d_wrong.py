"""A subtly wrong answer to exercise 6: the base pose is used without inverting it."""
import numpy as np


def pixel_to_camera(u, v, depth, K):
    u, v, d = (np.asarray(x, dtype=float).reshape(-1) for x in (u, v, depth))
    return np.stack([(u - K[0, 2]) * d / K[0, 0], (v - K[1, 2]) * d / K[1, 1], d], axis=1)


def transform(T, points):
    return np.asarray(points, dtype=float) @ T[:3, :3].T + T[:3, 3]


def pixel_to_base(u, v, depth, K, T_world_camera, T_world_base):
    return transform(T_world_base @ T_world_camera, pixel_to_camera(u, v, depth, K))

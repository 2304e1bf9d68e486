"""Checks of exercise 6 (pixel to 3D, paper section III-D), 10 points.

Each check calls an implementation (the student's module, or REFERENCE: the library's own
t2f_lite.robot.pixel_to_3d) on seeded pixels, depths and rigs and records what it returns; the grader
compares the two records (t2f_lite/grading.py).
"""
from __future__ import annotations

import types

import numpy as np

from t2f_lite.grading import Check, Recorder
from t2f_lite.robot import pixel_to_3d as ref
from t2f_lite.sim import camera


def _pixel_to_base(u, v, depth, K, T_world_camera, T_world_base):
    """The exercise's pixel_to_base from the library's two steps (the library's own pixel_to_base
    uses the t2f_lite rig)."""
    return ref.transform(np.linalg.inv(T_world_base) @ T_world_camera, ref.pixel_to_camera(u, v, depth, K))


REFERENCE = types.SimpleNamespace(pixel_to_camera=ref.pixel_to_camera, transform=ref.transform,
                                  pixel_to_base=_pixel_to_base)


BASE_HINT = ("the property that failed: both poses are given in the world frame, so the chain "
             "camera -> world -> base needs one of them inverted (your file gets the reference's "
             "pixel_to_camera and transform in this check); look at which one, and the order of the product")


def _pixels(seed: int, n: int = 40):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 223, n), rng.uniform(0, 223, n), rng.uniform(0.4, 1.1, n)


def _K(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    K = camera.intrinsics(224).copy()
    K[0, 0] *= rng.uniform(0.8, 1.2)  # fx != fy and an off-centre principal point, so swaps show
    K[1, 1] *= rng.uniform(0.8, 1.2)
    K[0, 2] += rng.uniform(-9, 9)
    K[1, 2] += rng.uniform(-9, 9)
    return K


def _random_pose(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Q, rng.uniform(-1, 1, 3)
    return T


def check_pixel_to_camera(m, out: Recorder) -> None:
    for seed in range(3):
        u, v, d = _pixels(seed)
        K = _K(seed)
        out.close(m.pixel_to_camera(u.copy(), v.copy(), d.copy(), K.copy()), atol=1e-9,
                  what="camera-frame points (N, 3)",
                  hint="the property that failed: the pinhole model inverted at the given depth, with "
                       "fx != fy and an off-centre principal point here; look at which entry of K goes "
                       "with u and which with v (notebook 08, 'Pixel to 3D')")


def check_transform(m, out: Recorder) -> None:
    rng = np.random.default_rng(5)
    for seed in range(3):
        T, p = _random_pose(seed), rng.normal(size=(25, 3))
        out.close(m.transform(T.copy(), p.copy()), atol=1e-9, what="transformed points",
                  hint="the property that failed: T_a_b maps points of frame b to frame a: rotate, then "
                       "translate; look at whether each point is a row or a column")


def check_pixel_to_base_true_rig(m, out: Recorder) -> None:
    u, v, d = _pixels(7)
    K = camera.intrinsics(224)
    out.close(m.pixel_to_base(u, v, d, K, camera.camera_to_world(), ref.base_to_world()), atol=1e-9,
              what="base-frame points (t2f_lite rig)", hint=BASE_HINT)


def check_pixel_to_base_random_rig(m, out: Recorder) -> None:
    for seed in range(3):
        u, v, d = _pixels(10 + seed)
        K, Tc, Tb = _K(seed), _random_pose(20 + seed), _random_pose(30 + seed)
        out.close(m.pixel_to_base(u, v, d, K.copy(), Tc.copy(), Tb.copy()), atol=1e-9,
                  what="base-frame points (random rig)", hint=BASE_HINT)


CHECKS = [
    Check("pixel_to_camera: back-projection with K", 3.0, check_pixel_to_camera),
    Check("transform: rotate then translate", 2.0, check_transform),
    Check("pixel_to_base on the t2f_lite rig", 2.0, check_pixel_to_base_true_rig,
          provide=("pixel_to_camera", "transform")),
    Check("pixel_to_base on random extrinsics", 3.0, check_pixel_to_base_random_rig,
          provide=("pixel_to_camera", "transform")),
]

"""Checks of exercise 6 (pixel to 3D, paper section III-D), 10 points; reference t2f_lite.pixel_to_3d."""
from __future__ import annotations

import types

import numpy as np

from t2f_lite import camera, pixel_to_3d as ref
from t2f_lite.grading import Check, assert_close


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


def check_pixel_to_camera(m: types.ModuleType) -> None:
    for seed in range(3):
        u, v, d = _pixels(seed)
        K = _K(seed)
        got = np.asarray(m.pixel_to_camera(u.copy(), v.copy(), d.copy(), K.copy()), dtype=float)
        assert got.shape == (len(u), 3), f"pixel_to_camera must return (N, 3), got {got.shape}"
        assert_close(got, ref.pixel_to_camera(u, v, d, K), atol=1e-9, what="camera-frame points")


def check_transform(m: types.ModuleType) -> None:
    rng = np.random.default_rng(5)
    for seed in range(3):
        T, p = _random_pose(seed), rng.normal(size=(25, 3))
        got = np.asarray(m.transform(T.copy(), p.copy()), dtype=float)
        assert_close(got, ref.transform(T, p), atol=1e-9, what="transformed points")


def check_pixel_to_base_true_rig(m: types.ModuleType) -> None:
    u, v, d = _pixels(7)
    K = camera.intrinsics(224)
    got = np.asarray(m.pixel_to_base(u, v, d, K, camera.camera_to_world(), ref.base_to_world()), dtype=float)
    assert_close(got, ref.pixel_to_base(u, v, d), atol=1e-9, what="base-frame points (t2f_lite rig)")


def check_pixel_to_base_random_rig(m: types.ModuleType) -> None:
    for seed in range(3):
        u, v, d = _pixels(10 + seed)
        K, Tc, Tb = _K(seed), _random_pose(20 + seed), _random_pose(30 + seed)
        want = ref.transform(np.linalg.inv(Tb) @ Tc, ref.pixel_to_camera(u, v, d, K))
        got = np.asarray(m.pixel_to_base(u, v, d, K.copy(), Tc.copy(), Tb.copy()), dtype=float)
        assert_close(got, want, atol=1e-9, what="base-frame points (random rig)")


CHECKS = [
    Check("pixel_to_camera: back-projection with K", 3.0, check_pixel_to_camera),
    Check("transform: rotate then translate", 2.0, check_transform),
    Check("pixel_to_base on the t2f_lite rig", 2.0, check_pixel_to_base_true_rig),
    Check("pixel_to_base on random extrinsics", 3.0, check_pixel_to_base_random_rig),
]

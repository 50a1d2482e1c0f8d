"""Rotations and affine maps of points: the small linear algebra of posing and skinning.

Plain arrays in and out: rotation matrices (3, 3) acting on column vectors, rotation vectors
(3,) in radians, affine maps (3, 4) as ``[linear | translation]``; any frame.
"""

from __future__ import annotations

import numpy as np


def skew(u: np.ndarray) -> np.ndarray:
    """(..., 3, 3) cross-product matrices of the vectors u (..., 3)."""
    S = np.zeros(u.shape + (3,))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -u[..., 2], u[..., 1], -u[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = u[..., 2], -u[..., 1], u[..., 0]
    return S


def right_jacobian(w: np.ndarray) -> np.ndarray:
    """SO(3)'s right Jacobians (..., 3, 3) at the rotation vectors w (..., 3):
    exp(w + dw) = exp(w) exp(J_r dw)."""
    w = np.asarray(w, float)
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    small = t < 1e-6  # the series' first terms, where the closed form divides by zero
    ts = np.where(small, 1.0, t)
    a = np.where(small, 0.5, (1 - np.cos(ts)) / ts**2)
    b = np.where(small, 0.0, (ts - np.sin(ts)) / ts**3)
    return np.eye(3) - a * K + b * (K @ K)


def affine(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The affine maps M (..., 3, 4) (or linear, (..., 3, 3)) applied to the points x (..., 3),
    broadcast: as sums of columns, 3 times faster than NumPy's matmul on stacks of 3x3 matrices."""
    y = M[..., 3] + M[..., 0] * x[..., 0:1] if M.shape[-1] == 4 else M[..., 0] * x[..., 0:1]
    return y + M[..., 1] * x[..., 1:2] + M[..., 2] * x[..., 2:3]


def minimal_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) turning direction ``a`` onto direction ``b`` (no twist)."""
    from scipy.spatial.transform import Rotation  # here: 0.2 s of every start-up

    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-9:
        if c > 0:
            return np.eye(3)
        # Half turn about any axis perpendicular to a.
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        return Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    angle = np.arctan2(np.linalg.norm(v), c)
    return Rotation.from_rotvec(angle * v / np.linalg.norm(v)).as_matrix()


def twist_to(R: np.ndarray, axis: np.ndarray, current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Compose ``R`` with the turn about ``axis`` that brings ``current`` (after R) towards ``target``."""
    from scipy.spatial.transform import Rotation

    axis = axis / np.linalg.norm(axis)
    c = R @ current
    c = c - axis * np.dot(c, axis)
    t = target - axis * np.dot(target, axis)
    if np.linalg.norm(c) < 1e-9 or np.linalg.norm(t) < 1e-9:
        return R
    ang = np.arctan2(np.dot(np.cross(c, t), axis), np.dot(c, t))
    return Rotation.from_rotvec(ang * axis).as_matrix() @ R

"""Which way a standing body faces: its hull's chest axis, its yaw, its feet against the silhouettes, its mirror.

Joints are HAnim names to world points (metres, +Y up); yaws are degrees about +Y, 0 facing +Z
and 90 facing +X.
"""

from __future__ import annotations

import numpy as np

from avatar_steps import body as body_mod

FEET_TOLERANCE_PX = 2.0  # a foot vertex this far outside a silhouette counts as outside it
CHEST_BAND = (0.55, 0.72)  # fractions of the height: the chest, below the shoulders and the neck


def feet_outside(vertices: np.ndarray, cameras, fields, tolerance_px: float = FEET_TOLERANCE_PX) -> float:
    """The share of the body's foot vertices (world, (N, 3) of the model's mesh) that some view
    sees more than ``tolerance_px`` outside its silhouette (``fields``: the views'
    :func:`avatar_steps.mapping.silhouette_fields`), i.e. outside the visual hull.

    The silhouettes of a body facing backwards, its left and right exchanged, differ from the
    true ones mostly at the feet, which point forwards: at 4 views the robust cost can rank it
    first, its feet cannot hide behind the heels of the true ones.
    """
    rig = body_mod.rig()
    feet = np.isin(rig.parts, [body_mod.PARTS.index("l_foot"), body_mod.PARTS.index("r_foot")])
    P = np.asarray(vertices, float)[feet]
    out = np.zeros(len(P), bool)
    for cam, (sd, _, _) in zip(cameras, fields):
        uv = cam.project(P)[0]
        u = np.clip(np.round(uv[:, 0]).astype(int), 0, sd.shape[1] - 1)
        v = np.clip(np.round(uv[:, 1]).astype(int), 0, sd.shape[0] - 1)
        out |= sd[v, u] > tolerance_px
    return float(out.mean()) if len(P) else 0.0


def fitted_yaw(joints: dict) -> float:
    """The facing of a body's joints about +Y, degrees in [0, 360) (0 faces +Z, 90 faces +X)."""
    left = np.asarray(joints["l_hip"], float) - np.asarray(joints["r_hip"], float)
    fwd = np.cross(left, [0.0, 1.0, 0.0])
    return float(np.degrees(np.arctan2(fwd[0], fwd[2])) % 360.0)


def angle(a: float, b: float) -> float:
    """The angle between two facings, degrees in [0, 180]."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


def mirrored(joints: dict) -> dict:
    """The joints with left and right exchanged (``l_knee`` named ``r_knee`` and so on): the same
    points read as a body facing the other way."""
    swap = {"l_": "r_", "r_": "l_"}
    return {(swap[k[:2]] + k[2:] if k[:2] in swap else k): v for k, v in joints.items()}


def hull_frame(occupancy: np.ndarray, origin, voxel_size: float):
    """(floor y, height, centre (x, z), left-right axis (2,) in x-z, axis ratio) of a standing hull.

    The axis is the major principal axis of the hull's horizontal cross-section over the chest
    band (:data:`CHEST_BAND`); the ratio is its semi-axes' (>= 1: near 1 the facing is ambiguous).
    """
    ijk = np.argwhere(occupancy)
    X = np.asarray(origin, float) + (ijk + 0.5) * voxel_size
    y0, y1 = float(X[:, 1].min() - 0.5 * voxel_size), float(X[:, 1].max() + 0.5 * voxel_size)
    H = y1 - y0
    band = X[(X[:, 1] > y0 + CHEST_BAND[0] * H) & (X[:, 1] < y0 + CHEST_BAND[1] * H)][:, [0, 2]]
    if len(band) < 10:
        band = X[:, [0, 2]]
    c = band.mean(0)
    w, v = np.linalg.eigh(np.cov((band - c).T))
    ratio = float(np.sqrt(max(w[1], 1e-12) / max(w[0], 1e-12)))
    return y0, H, c, v[:, 1], ratio

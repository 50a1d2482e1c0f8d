"""Which way a standing body faces: its yaw, its feet against the silhouettes, its mirror.

Joints are HAnim names to world points (metres, +Y up); yaws are degrees about +Y, 0 facing +Z
and 90 facing +X.
"""

from __future__ import annotations

import numpy as np

from avatar_steps import body as body_mod

FEET_TOLERANCE_PX = 2.0  # a foot vertex this far outside a silhouette counts as outside it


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

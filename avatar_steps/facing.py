"""Which way a standing body faces: its hull's chest axis, its yaw, its feet against the silhouettes, its mirror.

Joints are HAnim names to world points (metres, +Y up); yaws are degrees about +Y, 0 facing +Z
and 90 facing +X.
"""

from __future__ import annotations

import numpy as np

from avatar_steps import body as body_mod

FEET_TOLERANCE_PX = 2.0  # a foot vertex this far outside a silhouette counts as outside it
CHEST_BAND = (0.55, 0.72)  # fractions of the height: the chest, below the shoulders and the neck
# What a standing person's body cannot do. The torso turns up to about 45 degrees over the
# pelvis (the population's 30); the arms' or the legs' sides exchanged turn a body's shoulders'
# left-right to 180 degrees less that from its hips', 135 or more. Shoulders a fit put far off
# turn them by up to about 105 (the calibration half's winners of the geometric skeleton to 90,
# evaluation members 57 and 59 to 105, which exchanging the arms made swapped).
MAX_TORSO_TWIST_DEG = 135.0
# A knee bends forwards: the model's straight leg already puts the knee 4 % of the hip-to-ankle
# distance in front of that line (the calibration half's true knees: +0.02 to +0.17), so a knee
# this far behind it bends backwards, as the legs of a body facing the wrong way do.
MIN_KNEE_BEND = -0.03
# A foot points forwards, turned out at most a few tens of degrees: its vertices' centre lies in
# front of the ankle along the pelvis's facing (cosine of the angle, horizontal).
MIN_FOOT_COS = 0.0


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


def pelvis_forward(joints: dict) -> np.ndarray:
    """(3,) horizontal unit facing of the pelvis: cross(left hip - right hip, up)."""
    f = np.cross(np.asarray(joints["l_hip"], float) - np.asarray(joints["r_hip"], float), [0.0, 1.0, 0.0])
    f[1] = 0.0
    return f / max(float(np.linalg.norm(f)), 1e-12)


def implausible(joints: dict, vertices: np.ndarray | None = None) -> list:
    """What a fitted standing body does that no person can (empty when nothing): the shoulders'
    left-right turned against the hips' (:data:`MAX_TORSO_TWIST_DEG`), both knees bent
    backwards (:data:`MIN_KNEE_BEND`), both feet pointing backwards (:data:`MIN_FOOT_COS`; with
    ``vertices``, the model's mesh (N, 3) world, whose foot parts give the feet).

    Silhouettes cannot tell these from the truth at few views (a body facing backwards casts
    nearly the same ones, and so does one whose arms alone are read the other way round), but
    the joints can: each is one line, such as ``"both knees bent backwards"``.
    """
    J = {k: np.asarray(v, float) for k, v in joints.items()}
    out = []
    hips, shoulders = (J["l_hip"] - J["r_hip"])[[0, 2]], (J["l_shoulder"] - J["r_shoulder"])[[0, 2]]
    cos = float(hips @ shoulders) / max(float(np.linalg.norm(hips) * np.linalg.norm(shoulders)), 1e-12)
    twist = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    if twist > MAX_TORSO_TWIST_DEG:
        out.append(f"torso turned {twist:.0f} degrees over the hips")
    fwd = pelvis_forward(J)
    rig = body_mod.rig() if vertices is not None else None
    knees, feet = [], []
    for s in "lr":
        hip, knee, ankle = J[f"{s}_hip"], J[f"{s}_knee"], J[f"{s}_ankle"]
        d = ankle - hip
        t = float(np.clip((knee - hip) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
        knees.append(float((knee - hip - t * d) @ fwd) / max(float(np.linalg.norm(d)), 1e-12) < MIN_KNEE_BEND)
        if rig is not None:
            foot = np.asarray(vertices, float)[rig.parts == body_mod.PARTS.index(f"{s}_foot")].mean(0) - ankle
            foot[1] = 0.0
            feet.append(float(foot @ fwd) < MIN_FOOT_COS * float(np.linalg.norm(foot)))
    # Both of them: a body facing backwards has both legs the wrong way, while one leg the fit
    # could not place (under a skirt, 57 cm off at the ankle on evaluation member 17) may end
    # with its knee behind.
    if all(knees):
        out.append("both knees bent backwards")
    if feet and all(feet):
        out.append("both feet pointing backwards")
    return out


def fitted_yaw(joints: dict) -> float:
    """The facing of a body's joints about +Y, degrees in [0, 360) (0 faces +Z, 90 faces +X)."""
    fwd = pelvis_forward(joints)
    return float(np.degrees(np.arctan2(fwd[0], fwd[2])) % 360.0)


def angle(a: float, b: float) -> float:
    """The angle between two facings, degrees in [0, 180]."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


LIMB_JOINTS = {"arms": ("shoulder", "elbow", "wrist", "hand_tip"), "legs": ("hip", "knee", "ankle", "toe_tip")}


def mirrored(joints: dict, limbs=("arms", "legs")) -> dict:
    """The joints with left and right exchanged (``l_knee`` named ``r_knee`` and so on): the same
    points read as a body facing the other way. ``limbs``: only those of :data:`LIMB_JOINTS`
    exchanged (``("arms",)``: the arms read the other way round, the legs as they were)."""
    swap = {"l_": "r_", "r_": "l_"}
    names = {n for limb in limbs for n in LIMB_JOINTS[limb]}

    def turned(k):  # every sided joint when both limbs are (the hands' and feet's too)
        return k[:2] in swap and (set(limbs) >= set(LIMB_JOINTS) or k[2:] in names)

    return {(swap[k[:2]] + k[2:] if turned(k) else k): v for k, v in joints.items()}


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

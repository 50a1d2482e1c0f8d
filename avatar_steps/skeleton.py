"""Skeleton fitting: from the sliced hull to an 18-limb HAnim skeleton (paper section 3.1).

The centroids of the hull's slices are grouped into body parts, each group is
fitted a line by total least squares (orthogonal errors, through the SVD), and
the limbs are identified from position, connectivity and proportions as the
paper does:

* the two **legs** are the two parts that stand on the floor; going up, the
  slice where they join is the **crotch**;
* the **feet** point forward: with the torso's cross-section (its major axis
  runs left-right) they give the body's facing, hence left and right;
* the **torso** is the central chain of blobs above the crotch; where the
  arms join it (a split seen from above) are the **armpits**; its narrowest
  slice between shoulders and head top is the **neck**, the part above it the
  **head**;
* the **arms** are what remains once legs, torso (the chest's ellipse carried
  up to the neck) and head are taken away: the two largest parts, one on each
  side. Each is sliced again along its own main axis (X, Y or Z).

The generic reference skeleton (the Anny body's own, :data:`REFERENCE`, in
fractions of the body height) then places the joints along each part's
centroid curve by arc length from its free end (ankle up the leg, fingertip
down the arm), so bent limbs keep their bone lengths. Units: metres, world
frame, +Y up. The parts' finders and the curve geometry (lines, walks) are in
:mod:`avatar_steps.limbs`; :func:`fit_skeleton` runs legs, torso and arms in turn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps import limbs
from avatar_steps.errors import SkeletonError
from avatar_steps.hull import Grid
from avatar_steps.limbs import UP, at_height, find_legs, fit_line, path_index_after, smooth, split_point, walk
from avatar_steps.pieces import check_one_body
from avatar_steps.slicing import Slices

# The reference skeleton: Anny's neutral body (shape 0.5), rest pose, as fractions of its
# height (floor to head top, 1.626 m); tests/test_skeleton.py checks these against the model.
REFERENCE = {
    # bone lengths and heights of the reference skeleton
    "ankle_height": 0.0436,
    "shin": 0.2474,
    "thigh": 0.2409,
    "upper_arm": 0.1553,
    "forearm": 0.1397,
    "hand": 0.1121,
    "hip_height": 0.5278,
    "sacroiliac_height": 0.5238,
    "vl1_height": 0.6184,
    "vc7_height": 0.8481,
    "shoulder_height": 0.7914,
    "skullbase_below_top": 0.0923,
    # offsets from the hull's features to the joints, body frame (forward F, left L, up),
    # calibrated on the reference body's own hull (workflow/scripts/calibrate_skeleton.py)
    "hip_offset": (-0.0146, 0.0173),  # (forward, outward) from the thigh's centroid line
    "sacroiliac_forward": -0.0569,  # from the thighs' centroid lines' midpoint
    "vl1_forward": -0.0422,
    "vc7_forward": -0.005,
    "skullbase_forward": -0.0128,
    "shoulder_forward": -0.0121,  # from the chest's centre line, fraction of the height
    "shoulder_width": 1.0521,  # outward, in semi-axes of the chest's cross-section
}

# The 18 limbs, as (parent joint, child joint); HumanoidRoot sits between the hips.
LIMBS = [
    ("sacroiliac", "l_hip"),
    ("l_hip", "l_knee"),
    ("l_knee", "l_ankle"),
    ("l_ankle", "l_toe_tip"),
    ("sacroiliac", "r_hip"),
    ("r_hip", "r_knee"),
    ("r_knee", "r_ankle"),
    ("r_ankle", "r_toe_tip"),
    ("sacroiliac", "vl1"),
    ("vl1", "vc7"),
    ("vc7", "skullbase"),
    ("skullbase", "head_top"),
    ("vc7", "l_shoulder"),
    ("l_shoulder", "l_elbow"),
    ("l_elbow", "l_wrist"),
    ("vc7", "r_shoulder"),
    ("r_shoulder", "r_elbow"),
    ("r_elbow", "r_wrist"),
]
EVAL_JOINTS = (
    "HumanoidRoot",
    "skullbase",
    "l_hip",
    "r_hip",
    "l_knee",
    "r_knee",
    "l_ankle",
    "r_ankle",
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
)


@dataclass
class Skeleton:
    joints: dict  # HAnim name -> (3,) metres
    limbs: list  # [(parent, child)]
    boundaries: dict  # body-part boundaries: name -> {"point", "normal", "y"...}
    parts: dict  # part name -> centroid curve (k, 3) used for its lines
    forward: np.ndarray  # unit facing direction (horizontal)
    height: float
    # "skeleton" (read from the slices), "refined" (read, then moved to the body model fitted
    # from them) or "search" (the body model's pose search)
    source: str = "skeleton"
    search: dict | None = None  # the pose search's ranking of its hypotheses, where it ran
    agreement: float | None = None  # mean silhouette IoU of the reference aligned to the geometric skeleton
    sides: dict | None = None  # robust costs of the body posed as read and mirrored (left and right exchanged)
    aligned: object = None  # (reference, aligned) the check made, for the pipeline to reuse; not written
    read: dict | None = None  # the joints read from the slices, where the body model moved them


@dataclass
class _Trunk:
    """The body's vertical frame and its trunk: the central chain of blobs from the crotch up to
    the head top, where the arms join it and where the neck is."""

    y_floor: float
    y_crotch: float
    y_top: float  # head top
    H: float  # body height, floor to head top
    chain: list  # blob ids, the crotch first
    cj: np.ndarray  # their centroids (k, 3)
    y_arm: float  # armpits
    chest: list  # blobs just under the armpits
    neck_i: int  # index in ``chain`` of the neck

    def axis_at(self, y):
        cj = self.cj
        k = int(np.clip(np.searchsorted(cj[:, 1], y), 0, len(cj) - 1))
        return np.array([cj[k, 0], y, cj[k, 2]])


def fit_skeleton(occupancy: np.ndarray, grid: Grid, sl: Slices, reference: dict | None = None) -> Skeleton:
    """Fit the 18-limb skeleton to a hull and its tracked Y slices.

    Raises :class:`SkeletonError` naming the part it could not find when the
    hull is not one standing person (no two legs, no head, not both arms,
    lying, too small). ``reference`` replaces :data:`REFERENCE` (calibration).
    """
    R = dict(REFERENCE if reference is None else reference)
    vs = grid.voxel_size
    j_floor, y_floor, H0 = _standing_body(occupancy, grid)
    big = sl.area >= max(4e-4, 0.99 * vs**2)
    crotch_blob, leg_blobs = find_legs(sl, big, j_floor, y_floor, H0, vs)
    leg_curves = [limbs.per_slice_centroids(sl, lb) for lb in leg_blobs]
    trunk = _trunk(sl, big, grid, crotch_blob, y_floor, H0)
    leg_curves, leg_blobs, F, Lv = _facing_and_sides(sl, big, trunk, leg_curves, leg_blobs, vs)
    win = max(3, int(round(0.04 / vs)))
    joints, parts, hip_lines = _fit_legs(trunk, leg_curves, F, Lv, vs, win, R)
    torso_joints, torso_parts, centre, chest_left = _fit_torso(sl, trunk, hip_lines, F, Lv, R)
    joints.update(torso_joints)
    parts.update(torso_parts)
    arm_joints, arm_parts = _fit_arms(occupancy, grid, sl, trunk, leg_blobs, centre, chest_left, win, R)
    joints.update(arm_joints)
    parts.update(arm_parts)
    _check_proportions(joints, trunk.H, R)
    parts_bounds = limbs.boundaries(sl, joints, crotch_blob, trunk.chain, trunk.neck_i, trunk.y_arm, F)
    return Skeleton(joints, LIMBS, parts_bounds, parts, F, trunk.H)


def _standing_body(occupancy: np.ndarray, grid: Grid):
    """The hull's lowest slice, floor height and height (j_floor, y_floor, H0); refuses a hull
    that is empty, several bodies, too small or lying."""
    vs = grid.voxel_size
    if not occupancy.any():
        raise SkeletonError("hull", "a non-empty hull")
    check_one_body(occupancy, vs)
    ys = np.nonzero(occupancy.any(axis=(0, 2)))[0]
    y_floor = grid.origin[1] + ys[0] * vs
    hull_top = grid.origin[1] + (ys[-1] + 1) * vs
    H0 = hull_top - y_floor
    xs = np.nonzero(occupancy.any(axis=(1, 2)))[0]
    zs = np.nonzero(occupancy.any(axis=(0, 1)))[0]
    width = max(len(xs), len(zs)) * vs
    if H0 < 0.8:
        raise SkeletonError("body", f"a standing person at least 0.8 m tall (the hull is {H0:.2f} m high)")
    if H0 < 1.1 * width:
        raise SkeletonError(
            "body", f"a standing, vertical body (the hull is {H0:.2f} m high but {width:.2f} m wide: lying?)"
        )
    return ys[0], y_floor, H0


def _trunk(sl: Slices, big, grid: Grid, crotch_blob: int, y_floor: float, H0: float) -> _Trunk:
    """Torso and head: the central chain of blobs from the crotch up to the head top, its armpits,
    chest and neck (the narrowest slice between shoulders and head top)."""
    vs = grid.voxel_size
    y_crotch = sl.centroid[crotch_blob, 1]
    chain = limbs.central_chain(sl, big, crotch_blob)
    cj = np.array([sl.centroid[b] for b in chain])
    area = np.array([sl.area[b] for b in chain])
    y_top = grid.origin[1] + (sl.index[chain[-1]] + 1) * vs
    H = y_top - y_floor
    if H < 0.7 * H0 or H < 0.8:
        raise SkeletonError("head", "a head on top of the torso (the central part of the hull ends too low)")
    y_arm = limbs.armpit_height(sl, big, chain, y_crotch, y_floor, H)
    lower = (cj[:, 1] > y_arm - 0.07 * H) & (cj[:, 1] < y_arm - 0.01 * H)
    if not lower.any():
        lower = cj[:, 1] < y_arm
    chest = [chain[i] for i in np.nonzero(lower)[0]]
    band = (cj[:, 1] > y_floor + 0.80 * H) & (cj[:, 1] < y_floor + 0.93 * H)
    if not band.any():
        raise SkeletonError("head", "a head above the shoulders (no slice of the hull where a neck should be)")
    neck_i = np.nonzero(band)[0][np.argmin(area[band])]
    head_blobs = chain[neck_i:]
    if len(head_blobs) < 3:
        raise SkeletonError("head", "a head above the neck")
    return _Trunk(y_floor, y_crotch, y_top, H, chain, cj, y_arm, chest, neck_i)


def _facing_and_sides(sl: Slices, big, trunk: _Trunk, leg_curves, leg_blobs, vs: float):
    """The facing F (the pelvis's cross-section, signed by the feet) and left Lv (up x F); the
    legs' centroid curves and blobs reordered left leg first."""
    y_floor, y_crotch, H = trunk.y_floor, trunk.y_crotch, trunk.H
    hips_xz = np.mean([c[-1] for c in leg_curves], axis=0)
    pelvis = limbs.central_blob(sl, big, y_crotch + 0.06 * H, hips_xz)
    foot_dir = np.zeros(3)
    for c in leg_curves:
        low = c[c[:, 1] <= c[0, 1] + 0.04 * H]
        shin = c[(c[:, 1] >= y_floor + 0.12 * H) & (c[:, 1] <= y_floor + 0.2 * H)]
        if len(low) and len(shin):
            foot_dir += low.mean(0) - shin.mean(0)
    foot_dir[1] = 0
    if np.linalg.norm(foot_dir) < max(vs, 0.03):
        raise SkeletonError(
            "feet",
            "feet that point forward, to tell front from back (the hull's feet are "
            f"not resolved: {np.linalg.norm(foot_dir) * 100:.1f} cm of foot at a {vs * 100:.1f} cm voxel)",
        )
    F = limbs.facing(sl, pelvis, foot_dir)
    Lv = np.cross(UP, F)
    mid = [c[len(c) // 2] for c in leg_curves]
    if np.dot(mid[0] - mid[1], Lv) < 0:
        leg_curves, leg_blobs = leg_curves[::-1], leg_blobs[::-1]
    return leg_curves, leg_blobs, F, Lv


def _fit_legs(trunk: _Trunk, leg_curves, F, Lv, vs: float, win: int, R: dict):
    """Ankles, knees, hips, toe tips and the HumanoidRoot; the legs' parts; the thighs' centroid
    lines at hip height (for the sacroiliac)."""
    y_floor, y_crotch, H = trunk.y_floor, trunk.y_crotch, trunk.H
    joints, parts = {}, {}
    hip_y = y_floor + R["hip_height"] * H
    hip_lines = []
    for side, sgn, curve in (("l", 1.0, leg_curves[0]), ("r", -1.0, leg_curves[1])):
        y_ank = curve[0, 1] - 0.5 * vs + R["ankle_height"] * H
        shin_pts = curve[(curve[:, 1] >= y_ank + 0.06 * H) & (curve[:, 1] <= y_ank + 0.18 * H)]
        if len(shin_pts) < 2:
            shin_pts = curve[curve[:, 1] >= y_ank]
        ankle = at_height(*fit_line(shin_pts), y_ank)
        thigh_pts = curve[curve[:, 1] >= y_crotch - 0.15 * H]
        hip_line = at_height(*fit_line(thigh_pts), hip_y)
        hip_lines.append(hip_line)
        hip = hip_line + F * R["hip_offset"][0] * H + sgn * Lv * R["hip_offset"][1] * H
        path = np.vstack([ankle, smooth(curve[curve[:, 1] > y_ank + 0.5 * vs], win)])
        knee = split_point(path, ankle, hip, R["shin"] / (R["shin"] + R["thigh"]))
        joints[f"{side}_ankle"], joints[f"{side}_knee"], joints[f"{side}_hip"] = ankle, knee, hip
        toe = ankle + F * 0.12 * H
        toe[1] = curve[0, 1] - 0.5 * vs
        joints[f"{side}_toe_tip"] = toe
        parts[f"{side}_leg"] = np.vstack([path, hip])
    hips_mid = 0.5 * (joints["l_hip"] + joints["r_hip"])
    joints["HumanoidRoot"] = hips_mid
    return joints, parts, hip_lines


def _neck_joints(trunk: _Trunk, chest_fwd, R: dict) -> dict:
    """vc7 and skullbase: on the trunk's axis, moved along the chest's forward direction."""
    y_floor, H = trunk.y_floor, trunk.H
    return {
        "vc7": trunk.axis_at(y_floor + R["vc7_height"] * H) + chest_fwd * R["vc7_forward"] * H,
        "skullbase": trunk.axis_at(trunk.y_top - R["skullbase_below_top"] * H) + chest_fwd * R["skullbase_forward"] * H,
    }


def _fit_torso(sl: Slices, trunk: _Trunk, hip_lines, F, Lv, R: dict):
    """The spine's joints up to the head top and the torso's and head's parts; the chest's centre
    and left-right axis (for the arms)."""
    y_floor, H, cj, chest = trunk.y_floor, trunk.H, trunk.cj, trunk.chest
    joints = {}
    centre = limbs.chest_centre(sl, chest)
    chest_left = limbs.chest_left(sl, chest, Lv)
    chest_fwd = np.cross(chest_left, UP)
    joints["sacroiliac"] = (
        np.mean(hip_lines, axis=0)
        + UP * (R["sacroiliac_height"] - R["hip_height"]) * H
        + F * R["sacroiliac_forward"] * H
    )
    y_vl1 = y_floor + R["vl1_height"] * H
    joints["vl1"] = (trunk.axis_at(y_vl1) if y_vl1 < trunk.y_arm else np.array([centre[0], y_vl1, centre[2]])) + F * R[
        "vl1_forward"
    ] * H
    joints.update(_neck_joints(trunk, chest_fwd, R))
    joints["head_top"] = np.array([cj[-1, 0], trunk.y_top, cj[-1, 2]])
    parts = {"torso": cj[: trunk.neck_i + 1], "head": cj[trunk.neck_i :]}
    return joints, parts, centre, chest_left


def _fit_arms(occupancy, grid: Grid, sl: Slices, trunk: _Trunk, leg_blobs, centre, chest_left, win: int, R: dict):
    """Shoulders, elbows, wrists and hand tips, with vc7 and skullbase again when the arms' roots
    give the shoulders' axis; the arms' parts. The arms are what is left once legs, torso and
    head are taken away."""
    vs, H, chest = grid.voxel_size, trunk.H, trunk.chest
    joints, parts = {}, {}
    arm_mask = limbs.arm_candidates(occupancy, grid, sl, leg_blobs, trunk.chain, chest, trunk.y_arm, trunk.neck_i)
    arms = limbs.arm_components(arm_mask, grid, max(4e-4, 20 * vs**3), centre, chest_left)
    if len(arms) < 2:
        raise SkeletonError("arms", f"two arms beside the torso (found {len(arms)})")
    y_sh = trunk.y_floor + R["shoulder_height"] * H
    half_width = float(np.median(sl.alpha[chest]))
    curves = [limbs.limb_curve(pts, grid, centre) for pts in arms]
    chest_fwd = np.cross(chest_left, UP)
    # The shoulders' axis: through the arms' roots (the chest's own cross-section is too round
    # to orient a turned torso reliably), signed like the first estimate.
    axis = curves[0][-1] - curves[1][-1]
    axis[1] = 0.0
    if np.linalg.norm(axis) > 1e-6:
        chest_left = axis / np.linalg.norm(axis)
        chest_fwd = np.cross(chest_left, UP)
        joints.update(_neck_joints(trunk, chest_fwd, R))
    for side, sgn, curve in (("l", 1.0, curves[0]), ("r", -1.0, curves[1])):
        shoulder = (
            np.array([centre[0], y_sh, centre[2]])
            + chest_fwd * R["shoulder_forward"] * H
            + sgn * chest_left * R["shoulder_width"] * half_width
        )
        tip = curve[0]
        path = smooth(curve, win)
        path[0] = tip
        wrist = walk(path, [R["hand"] * H])[0]
        rest = np.vstack([wrist, path[path_index_after(path, R["hand"] * H) :], shoulder])
        elbow = split_point(rest, wrist, shoulder, R["forearm"] / (R["forearm"] + R["upper_arm"]))
        joints[f"{side}_wrist"], joints[f"{side}_elbow"], joints[f"{side}_shoulder"] = wrist, elbow, shoulder
        joints[f"{side}_hand_tip"] = tip
        parts[f"{side}_arm"] = np.vstack([shoulder, rest[::-1][1:], tip])
    return joints, parts


def _check_proportions(joints: dict, H: float, R: dict) -> None:
    """Refuse a skeleton whose limbs are far from human proportions (a misread hull)."""
    spans = {
        "left arm": (joints["l_hand_tip"], joints["l_shoulder"], R["hand"] + R["forearm"] + R["upper_arm"]),
        "right arm": (joints["r_hand_tip"], joints["r_shoulder"], R["hand"] + R["forearm"] + R["upper_arm"]),
        "left leg": (joints["l_ankle"], joints["l_hip"], R["shin"] + R["thigh"]),
        "right leg": (joints["r_ankle"], joints["r_hip"], R["shin"] + R["thigh"]),
    }
    got = {}
    for name, (a, b, frac) in spans.items():
        length = float(np.linalg.norm(a - b))
        got[name] = length
        if not 0.6 * frac * H <= length <= 1.5 * frac * H:
            raise SkeletonError(
                name,
                f"a limb of human proportions (found {length:.2f} m, expected about "
                f"{frac * H:.2f} m for a body {H:.2f} m tall)",
            )
    for a, b in (("left arm", "right arm"), ("left leg", "right leg")):
        if abs(got[a] - got[b]) > 0.3 * max(got[a], got[b]):
            raise SkeletonError(a, f"about the length of the {b} ({got[a]:.2f} m against {got[b]:.2f} m)")


def skeleton_to_json(sk: Skeleton) -> dict:
    return {
        "joints": _points(sk.joints),
        "limbs": [list(limb) for limb in sk.limbs],
        "boundaries": {
            k: {kk: (vv.tolist() if isinstance(vv, np.ndarray) else vv) for kk, vv in v.items()}
            for k, v in sk.boundaries.items()
        },
        "forward": sk.forward.tolist(),
        "height_m": float(sk.height),
        "source": sk.source,
        **({"silhouette_agreement": sk.agreement} if sk.agreement is not None else {}),
        **({"sides_cost": sk.sides} if sk.sides is not None else {}),
        **({"search": sk.search} if sk.search is not None else {}),
        **({"read_joints": _points(sk.read)} if sk.read is not None else {}),
    }


def _points(joints: dict) -> dict:
    return {k: [float(x) for x in v] for k, v in joints.items()}


def joint_errors(joints: dict, truth: dict, names=EVAL_JOINTS) -> dict:
    """Euclidean error (metres) of each evaluation joint present in both."""
    return {
        k: float(np.linalg.norm(np.asarray(joints[k]) - np.asarray(truth[k])))
        for k in names
        if k in joints and k in truth
    }

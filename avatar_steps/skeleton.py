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
frame, +Y up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps.hull import Grid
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
    "hip_offset": (-0.0146, 0.0173),     # (forward, outward) from the thigh's centroid line
    "sacroiliac_forward": -0.0569,       # from the thighs' centroid lines' midpoint
    "vl1_forward": -0.0422,
    "vc7_forward": -0.005,
    "skullbase_forward": -0.0128,
    "shoulder_forward": -0.0121,         # from the chest's centre line, fraction of the height
    "shoulder_width": 1.0521,            # outward, in semi-axes of the chest's cross-section
}

# The 18 limbs, as (parent joint, child joint); HumanoidRoot sits between the hips.
LIMBS = [
    ("sacroiliac", "l_hip"), ("l_hip", "l_knee"), ("l_knee", "l_ankle"), ("l_ankle", "l_toe_tip"),
    ("sacroiliac", "r_hip"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"), ("r_ankle", "r_toe_tip"),
    ("sacroiliac", "vl1"), ("vl1", "vc7"), ("vc7", "skullbase"), ("skullbase", "head_top"),
    ("vc7", "l_shoulder"), ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"),
    ("vc7", "r_shoulder"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"),
]
EVAL_JOINTS = ("HumanoidRoot", "skullbase", "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle",
               "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist")
UP = np.array([0.0, 1.0, 0.0])


class SkeletonError(ValueError):
    """The hull cannot be read as one standing person; says which part was not found."""

    def __init__(self, part: str, expected: str):
        self.part = part
        self.expected = expected
        super().__init__(f"{part}: {expected}")


@dataclass
class Skeleton:
    joints: dict          # HAnim name -> (3,) metres
    limbs: list           # [(parent, child)]
    boundaries: dict      # body-part boundaries: name -> {"point", "normal", "y"...}
    parts: dict           # part name -> centroid curve (k, 3) used for its lines
    forward: np.ndarray   # unit facing direction (horizontal)
    height: float


def fit_line(points: np.ndarray, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """Total least squares line through (k, 3) points: (centroid, unit direction).

    Minimises the sum of squared orthogonal distances (the first right
    singular vector of the centred points). The direction's sign is arbitrary.
    """
    P = np.asarray(points, float)
    w = np.ones(len(P)) if weights is None else np.asarray(weights, float)
    c = (P * w[:, None]).sum(0) / w.sum()
    _, _, vt = np.linalg.svd((P - c) * np.sqrt(w)[:, None], full_matrices=False)
    return c, vt[0]


def walk(curve: np.ndarray, distances, tail_direction=None) -> np.ndarray:
    """Points at arc lengths ``distances`` along a polyline, extrapolated past its end.

    Past the last point the walk continues along ``tail_direction`` (default:
    the TLS direction of the curve's last third, pointing onwards).
    """
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if tail_direction is None:
        k = max(2, len(curve) // 3)
        _, d = fit_line(curve[-k:])
        if np.dot(d, curve[-1] - curve[-k]) < 0:
            d = -d
        tail_direction = d
    out = []
    for s in np.atleast_1d(distances):
        if s <= cum[-1]:
            i = int(np.clip(np.searchsorted(cum, s) - 1, 0, len(seg) - 1))
            t = (s - cum[i]) / max(seg[i], 1e-12)
            out.append(curve[i] + t * (curve[i + 1] - curve[i]))
        else:
            out.append(curve[-1] + (s - cum[-1]) * tail_direction)
    return np.array(out)


def smooth(curve: np.ndarray, window: int) -> np.ndarray:
    """Moving average along a (k, 3) curve, ends kept (shorter windows there)."""
    if window <= 1 or len(curve) < 3:
        return curve
    h = window // 2
    c = np.cumsum(np.vstack([np.zeros((1, 3)), curve]), axis=0)
    idx = np.arange(len(curve))
    lo = np.clip(idx - h, 0, len(curve))
    hi = np.clip(idx + h + 1, 0, len(curve))
    return (c[hi] - c[lo]) / (hi - lo)[:, None]


class _UnionFind:
    def __init__(self, n):
        self.p = list(range(n))

    def find(self, a):
        while self.p[a] != a:
            self.p[a] = self.p[self.p[a]]
            a = self.p[a]
        return a

    def union(self, a, b):
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.p[rb] = ra
        return ra


def _per_slice_centroids(sl: Slices, blobs) -> np.ndarray:
    """Area-weighted centroid of the given blobs in each slice, ordered by slice (k, 3)."""
    blobs = np.asarray(sorted(blobs, key=lambda b: sl.index[b]))
    if len(blobs) == 0:
        return np.zeros((0, 3))
    idx = sl.index[blobs]
    uniq, inv = np.unique(idx, return_inverse=True)
    w = sl.area[blobs]
    c = np.zeros((len(uniq), 3))
    for k in range(3):
        c[:, k] = np.bincount(inv, w * sl.centroid[blobs, k]) / np.bincount(inv, w)
    return c


def fit_skeleton(occupancy: np.ndarray, grid: Grid, sl: Slices, reference: dict | None = None) -> Skeleton:
    """Fit the 18-limb skeleton to a hull and its tracked Y slices.

    Raises :class:`SkeletonError` naming the part it could not find when the
    hull is not one standing person (no two legs, no head, not both arms,
    lying, too small). ``reference`` replaces :data:`REFERENCE` (calibration).
    """
    R = dict(REFERENCE if reference is None else reference)
    vs = grid.voxel_size
    if not occupancy.any():
        raise SkeletonError("hull", "a non-empty hull")
    _check_one_body(occupancy, vs)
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
        raise SkeletonError("body", f"a standing, vertical body (the hull is {H0:.2f} m high but {width:.2f} m wide: lying?)")
    big = sl.area >= max(4e-4, 0.99 * vs ** 2)

    crotch_blob, leg_blobs = _legs(sl, big, ys[0], y_floor, H0, vs)
    y_crotch = sl.centroid[crotch_blob, 1]
    leg_curves = [_per_slice_centroids(sl, lb) for lb in leg_blobs]

    # ---- torso and head: the central chain of blobs from the crotch up to the head top
    chain = _central_chain(sl, big, crotch_blob)
    cj = np.array([sl.centroid[b] for b in chain])
    area = np.array([sl.area[b] for b in chain])
    y_top = grid.origin[1] + (sl.index[chain[-1]] + 1) * vs
    H = y_top - y_floor
    if H < 0.7 * H0 or H < 0.8:
        raise SkeletonError("head", "a head on top of the torso (the central part of the hull ends too low)")
    y_arm = _armpit_height(sl, big, chain, y_crotch, y_floor, H)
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

    # ---- facing: the pelvis's cross-section, signed by the feet; left = up x forward
    hips_xz = np.mean([c[-1] for c in leg_curves], axis=0)
    pelvis = _central_blob(sl, big, y_crotch + 0.06 * H, hips_xz)
    foot_dir = np.zeros(3)
    for c in leg_curves:
        low = c[c[:, 1] <= c[0, 1] + 0.04 * H]
        shin = c[(c[:, 1] >= y_floor + 0.12 * H) & (c[:, 1] <= y_floor + 0.2 * H)]
        if len(low) and len(shin):
            foot_dir += low.mean(0) - shin.mean(0)
    foot_dir[1] = 0
    if np.linalg.norm(foot_dir) < max(vs, 0.03):
        raise SkeletonError("feet", "feet that point forward, to tell front from back (the hull's feet are "
                            f"not resolved: {np.linalg.norm(foot_dir) * 100:.1f} cm of foot at a {vs * 100:.1f} cm voxel)")
    F = _facing(sl, pelvis, foot_dir)
    Lv = np.cross(UP, F)
    mid = [c[len(c) // 2] for c in leg_curves]
    if np.dot(mid[0] - mid[1], Lv) < 0:
        leg_curves, leg_blobs = leg_curves[::-1], leg_blobs[::-1]

    joints, parts = {}, {}
    win = max(3, int(round(0.04 / vs)))
    hip_y = y_floor + R["hip_height"] * H
    hip_lines = []
    for side, sgn, curve in (("l", 1.0, leg_curves[0]), ("r", -1.0, leg_curves[1])):
        y_ank = curve[0, 1] - 0.5 * vs + R["ankle_height"] * H
        shin_pts = curve[(curve[:, 1] >= y_ank + 0.06 * H) & (curve[:, 1] <= y_ank + 0.18 * H)]
        if len(shin_pts) < 2:
            shin_pts = curve[curve[:, 1] >= y_ank]
        ankle = _at_height(*fit_line(shin_pts), y_ank)
        thigh_pts = curve[curve[:, 1] >= y_crotch - 0.15 * H]
        hip_line = _at_height(*fit_line(thigh_pts), hip_y)
        hip_lines.append(hip_line)
        hip = hip_line + F * R["hip_offset"][0] * H + sgn * Lv * R["hip_offset"][1] * H
        path = np.vstack([ankle, smooth(curve[curve[:, 1] > y_ank + 0.5 * vs], win)])
        knee = _split_point(path, ankle, hip, R["shin"] / (R["shin"] + R["thigh"]))
        joints[f"{side}_ankle"], joints[f"{side}_knee"], joints[f"{side}_hip"] = ankle, knee, hip
        toe = ankle + F * 0.12 * H
        toe[1] = curve[0, 1] - 0.5 * vs
        joints[f"{side}_toe_tip"] = toe
        parts[f"{side}_leg"] = np.vstack([path, hip])
    hips_mid = 0.5 * (joints["l_hip"] + joints["r_hip"])
    joints["HumanoidRoot"] = hips_mid

    def axis_at(y):
        k = int(np.clip(np.searchsorted(cj[:, 1], y), 0, len(cj) - 1))
        return np.array([cj[k, 0], y, cj[k, 2]])

    centre = _chest_centre(sl, chest)
    chest_left = _chest_left(sl, chest, Lv)
    chest_fwd = np.cross(chest_left, UP)
    joints["sacroiliac"] = np.mean(hip_lines, axis=0) + UP * (R["sacroiliac_height"] - R["hip_height"]) * H + F * R["sacroiliac_forward"] * H
    y_vl1 = y_floor + R["vl1_height"] * H
    joints["vl1"] = (axis_at(y_vl1) if y_vl1 < y_arm else np.array([centre[0], y_vl1, centre[2]])) \
        + F * R["vl1_forward"] * H
    joints["vc7"] = axis_at(y_floor + R["vc7_height"] * H) + chest_fwd * R["vc7_forward"] * H
    joints["skullbase"] = axis_at(y_top - R["skullbase_below_top"] * H) + chest_fwd * R["skullbase_forward"] * H
    joints["head_top"] = np.array([cj[-1, 0], y_top, cj[-1, 2]])
    parts["torso"] = cj[: neck_i + 1]
    parts["head"] = cj[neck_i:]

    # ---- arms: what is left once legs, torso and head are taken away
    arm_mask = _arm_candidates(occupancy, grid, sl, leg_blobs, chain, chest, y_arm, neck_i)
    arms = _arm_components(arm_mask, grid, max(4e-4, 20 * vs ** 3), centre, chest_left)
    if len(arms) < 2:
        raise SkeletonError("arms", f"two arms beside the torso (found {len(arms)})")
    y_sh = y_floor + R["shoulder_height"] * H
    half_width = float(np.median(sl.alpha[chest]))
    curves = [_limb_curve(pts, grid, centre) for pts in arms]
    # The shoulders' axis: through the arms' roots (the chest's own cross-section is too round
    # to orient a turned torso reliably), signed like the first estimate.
    axis = curves[0][-1] - curves[1][-1]
    axis[1] = 0.0
    if np.linalg.norm(axis) > 1e-6:
        chest_left = axis / np.linalg.norm(axis)
        chest_fwd = np.cross(chest_left, UP)
        joints["vc7"] = axis_at(y_floor + R["vc7_height"] * H) + chest_fwd * R["vc7_forward"] * H
        joints["skullbase"] = axis_at(y_top - R["skullbase_below_top"] * H) + chest_fwd * R["skullbase_forward"] * H
    for side, sgn, curve in (("l", 1.0, curves[0]), ("r", -1.0, curves[1])):
        shoulder = np.array([centre[0], y_sh, centre[2]]) + chest_fwd * R["shoulder_forward"] * H \
            + sgn * chest_left * R["shoulder_width"] * half_width
        tip = curve[0]
        path = smooth(curve, win)
        path[0] = tip
        wrist = walk(path, [R["hand"] * H])[0]
        rest = np.vstack([wrist, path[path_index_after(path, R["hand"] * H):], shoulder])
        elbow = _split_point(rest, wrist, shoulder, R["forearm"] / (R["forearm"] + R["upper_arm"]))
        joints[f"{side}_wrist"], joints[f"{side}_elbow"], joints[f"{side}_shoulder"] = wrist, elbow, shoulder
        joints[f"{side}_hand_tip"] = tip
        parts[f"{side}_arm"] = np.vstack([shoulder, rest[::-1][1:], tip])

    _check_proportions(joints, H, R)
    boundaries = _boundaries(sl, joints, crotch_blob, chain, neck_i, y_arm, F)
    return Skeleton(joints, LIMBS, boundaries, parts, F, H)


PHANTOM_FRACTION = 0.10


def main_body(occupancy: np.ndarray, vs: float) -> tuple[np.ndarray, list]:
    """The hull without its phantom volumes: detached parts under :data:`PHANTOM_FRACTION` of
    the largest part's volume (with a few views, the silhouettes' cones also meet where no body
    is). Returns the cleaned occupancy and the volumes (litres) removed."""
    from scipy.ndimage import label

    lab, n = label(occupancy, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        return occupancy, []
    vol = np.bincount(lab.ravel())[1:] * vs ** 3
    main = vol.max()
    small = np.nonzero(vol < PHANTOM_FRACTION * main)[0]
    keep = np.ones(n + 1, bool)
    keep[0] = False
    keep[small + 1] = False
    return keep[lab], sorted((float(v * 1000) for v in vol[small]), reverse=True)


def _check_one_body(occupancy: np.ndarray, vs: float) -> None:
    """Refuse a hull made of several separate bodies (two people, a stray object)."""
    from scipy.ndimage import label

    lab, n = label(occupancy, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        return
    vol = np.bincount(lab.ravel())[1:] * vs ** 3
    parts = np.sort(vol)[::-1]
    others = parts[1:][parts[1:] > max(0.02 * parts[0], 0.001)]
    if len(others):
        raise SkeletonError("body", f"one person (the hull has {1 + len(others)} separate parts of "
                            + ", ".join(f"{v * 1000:.1f}" for v in [parts[0], *others]) + " litres)")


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
            raise SkeletonError(name, f"a limb of human proportions (found {length:.2f} m, expected about "
                                f"{frac * H:.2f} m for a body {H:.2f} m tall)")
    for a, b in (("left arm", "right arm"), ("left leg", "right leg")):
        if abs(got[a] - got[b]) > 0.3 * max(got[a], got[b]):
            raise SkeletonError(a, f"about the length of the {b} ({got[a]:.2f} m against {got[b]:.2f} m)")


def path_index_after(path: np.ndarray, distance: float) -> int:
    """Index of the first polyline vertex beyond arc length ``distance``."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    return int(np.searchsorted(cum, distance, side="right"))


def _at_height(c: np.ndarray, d: np.ndarray, y: float) -> np.ndarray:
    """Point of the line (c, d) at height y (its closest point to that height if it is flat)."""
    if abs(d[1]) > 0.25:
        return c + d * (y - c[1]) / d[1]
    return np.array([c[0], y, c[2]])


def _split_point(path: np.ndarray, a: np.ndarray, b: np.ndarray, ratio: float) -> np.ndarray:
    """The point p of the polyline where |p - a| / (|p - a| + |p - b|) = ratio (a knee, an elbow).

    Straight-line distances to both ends make it insensitive to the wiggle of
    the centroid curve, and a bent limb keeps its bone proportions.
    """
    fine = []
    for p, q in zip(path[:-1], path[1:]):
        t = np.linspace(0, 1, 8, endpoint=False)[:, None]
        fine.append(p + t * (q - p))
    fine.append(path[-1:])
    P = np.vstack(fine)
    da = np.linalg.norm(P - a, axis=1)
    db = np.linalg.norm(P - b, axis=1)
    r = da / np.maximum(da + db, 1e-12)
    return P[int(np.argmin(np.abs(r - ratio)))]


def _legs(sl: Slices, big, j_floor: int, y_floor: float, H: float, vs: float):
    """The crotch blob and the blobs of the two legs: parts standing on the floor, joined going up."""
    n = len(sl)
    uf = _UnionFind(n)
    floor_slices = int(np.ceil(0.10 / vs)) + 1
    is_floor = np.array([big[b] and sl.index[b] <= j_floor + floor_slices for b in range(n)])
    floor_of = {}  # root -> stands on the floor
    for b in np.argsort(sl.index, kind="stable").tolist():
        if not big[b]:
            continue
        roots = {uf.find(d) for d in sl.down[b] if big[d]}
        standing = [r for r in roots if floor_of.get(r, False)]
        if len(standing) >= 2 and sl.centroid[b, 1] - y_floor > 0.25 * H:
            j = sl.index[b]
            legs = [[k for k in range(n) if big[k] and sl.index[k] < j and uf.find(k) == r] for r in standing[:2]]
            for lb in legs:
                ylo, yhi = sl.centroid[lb, 1].min(), sl.centroid[lb, 1].max()
                if len(lb) < 4 or yhi - ylo < 0.2 * H:
                    raise SkeletonError("legs", "two legs reaching from the floor to the crotch")
            return b, legs
        f = is_floor[b] or any(floor_of.get(r, False) for r in roots)
        for r in roots:
            uf.union(b, r)
        floor_of[uf.find(b)] = f
    raise SkeletonError("legs", "two legs standing on the floor that join at a crotch (the hull does not split into two legs)")


def _central_blob(sl: Slices, big, y, xz):
    j = np.argmin(np.abs(sl.centroid[:, 1] - y) + np.where(big, 0, 1e9))
    cands = [b for b in range(len(sl)) if big[b] and sl.index[b] == sl.index[j]]
    d = [np.hypot(*(sl.centroid[b, [0, 2]] - xz[[0, 2]])) for b in cands]
    return cands[int(np.argmin(d))]


def _facing(sl: Slices, pelvis: int, foot_dir: np.ndarray) -> np.ndarray:
    """Unit facing direction: perpendicular to the pelvis's major axis, signed by the feet."""
    phi = sl.orientation[pelvis]  # from x towards z in a Y slice
    major = np.array([np.cos(phi), 0.0, np.sin(phi)])
    F = np.cross(major, UP)
    # A round pelvis section has no axis; a section that the thighs lengthen front to back
    # (sitting) has the wrong one: the feet then give the facing on their own.
    agree = abs(np.dot(F, foot_dir)) / max(np.linalg.norm(foot_dir), 1e-12)
    if (sl.eccentricity[pelvis] < 0.3 or agree < np.cos(np.radians(50))) and np.linalg.norm(foot_dir) > 1e-6:
        F = foot_dir
    F = F / np.linalg.norm(F)
    if np.dot(F, foot_dir) < 0:
        F = -F
    return F


def _central_chain(sl: Slices, big, start: int) -> list:
    """Blobs from ``start`` upwards, each the largest-overlap, nearest big blob above the last."""
    chain = [start]
    b = start
    while True:
        ups = [u for u in sl.up[b] if big[u]]
        if not ups:
            break
        c = sl.centroid[b]
        b = min(ups, key=lambda u: np.hypot(*(sl.centroid[u, [0, 2]] - c[[0, 2]])) - 0.5 * np.sqrt(sl.area[u]))
        chain.append(b)
    return chain


def _armpit_height(sl, big, chain, y_crotch, y_floor, H):
    """Where the arms join the torso.

    Scanning down from the shoulders, the first central blob that overlaps two
    big blobs below it (the torso splitting from an arm, as the paper's
    tracking marks it) is the armpit; a hand touching the hip lower down does
    not count. Arms held up or forward never split off below the shoulders:
    then the armpit is where the central blob's area first jumps above the
    waist's.
    """
    ceiling = y_floor + 0.80 * H
    for b in reversed(chain):
        y = sl.centroid[b, 1]
        if y > ceiling or y < y_crotch + 0.12 * H:
            continue
        if len([d for d in sl.down[b] if big[d]]) >= 2:
            return y
    base = [sl.area[b] for b in chain if y_crotch + 0.08 * H < sl.centroid[b, 1] < y_crotch + 0.18 * H]
    ref_area = np.median(base) if base else sl.area[chain[0]]
    for b in chain:
        y = sl.centroid[b, 1]
        if y_crotch + 0.12 * H < y < ceiling and sl.area[b] > 1.6 * ref_area:
            return y
    return ceiling


def _chest_left(sl, chest, Lv):
    """The chest's left-right axis (its cross-section's major axis), signed like ``Lv``."""
    phi = 0.5 * np.angle(np.sum(sl.area[chest] * np.exp(2j * sl.orientation[chest])))
    a = np.array([np.cos(phi), 0.0, np.sin(phi)])
    if np.mean(sl.eccentricity[chest]) < 0.3:
        a = Lv
    return a if np.dot(a, Lv) >= 0 else -a


def _chest_centre(sl, chest):
    w = sl.area[chest]
    return (sl.centroid[chest] * w[:, None]).sum(0) / w.sum()


def _arm_candidates(occ, grid, sl, leg_blobs, chain, chest, y_arm, neck_i):
    """Hull voxels that are neither legs, torso nor head."""
    labels = sl.labels
    vs = grid.voxel_size
    keep = occ.copy()
    remove = np.zeros(len(sl) + 1, bool)
    for lb in leg_blobs:
        remove[np.asarray(lb) + 1] = True
    j_arm = int(np.floor((y_arm - grid.origin[1]) / vs))
    head = set(chain[neck_i:])
    for b in chain:
        if sl.index[b] < j_arm or b in head:
            remove[b + 1] = True
    keep &= ~remove[labels]
    # The chest's ellipse, grown a little, carried from the armpits up to the neck.
    cx = np.median(sl.centroid[chest, 0])
    cz = np.median(sl.centroid[chest, 2])
    phi = 0.5 * np.angle(np.mean(np.exp(2j * sl.orientation[chest])))
    a = np.median(sl.alpha[chest]) * 1.1 + vs
    b = np.median(sl.beta[chest]) * 1.15 + vs
    X = grid.centers(0)[:, None] - cx
    Z = grid.centers(2)[None, :] - cz
    u = X * np.cos(phi) + Z * np.sin(phi)
    v = -X * np.sin(phi) + Z * np.cos(phi)
    inside = (u / a) ** 2 + (v / b) ** 2 <= 1.0
    j_neck = sl.index[chain[neck_i]]
    keep[:, j_arm:j_neck + 1, :] &= ~inside[:, None, :]
    return keep


def _arm_components(mask, grid, min_volume, centre, left):
    """Left and right arm voxels (point arrays), or fewer when they are not found.

    The two largest 26-connected parts, one each side of the chest's mid-plane.
    When the hull bridges both arms into one part (arms held together in
    front), that part is cut at the mid-plane.
    """
    from scipy.ndimage import label

    lab, n = label(mask, structure=np.ones((3, 3, 3), bool))
    if n == 0:
        return []
    counts = np.bincount(lab.ravel())[1:]
    order = np.argsort(-counts)
    vs3 = grid.voxel_size ** 3
    parts = []
    for k in order[:3]:
        if counts[k] * vs3 < min_volume:
            break
        P = grid.origin + (np.argwhere(lab == k + 1) + 0.5) * grid.voxel_size
        side = (P - centre) @ left
        if min((side > 0).sum(), (side < 0).sum()) * vs3 >= min_volume:
            parts.extend([P[side > 0], P[side < 0]])
        else:
            parts.append(P)
    sides = [float(np.mean((P - centre) @ left)) for P in parts]
    lefts = [P for P, s in zip(parts, sides) if s > 0]
    rights = [P for P, s in zip(parts, sides) if s < 0]
    out = []
    if lefts:
        out.append(max(lefts, key=len))
    if rights:
        out.append(max(rights, key=len))
    if len(out) == 2 and not lefts:
        return []
    return out if (lefts and rights) else out[:1]


def _limb_curve(points: np.ndarray, grid: Grid, root: np.ndarray) -> np.ndarray:
    """Centroid curve of a limb, from its free end towards ``root``.

    The limb is sliced again along the world axis closest to its main (TLS)
    direction, as the paper does along X and Z where Y slices do not cut it.
    """
    c, d = fit_line(points)
    ax = int(np.argmax(np.abs(d)))
    vs = grid.voxel_size
    k = np.floor((points[:, ax] - grid.origin[ax]) / vs).astype(int)
    uniq, inv = np.unique(k, return_inverse=True)
    cnt = np.bincount(inv)
    cen = np.stack([np.bincount(inv, points[:, i]) / cnt for i in range(3)], axis=1)
    # Free end first: the end farther from the torso.
    if np.linalg.norm(cen[0] - root) < np.linalg.norm(cen[-1] - root):
        cen = cen[::-1]
    # The tip: the limb's farthest point along its direction, on the first slice's centroid line.
    dd = d if np.dot(d, cen[0] - cen[-1]) > 0 else -d
    tip = points[np.argmax(points @ dd)]
    tip_on_axis = cen[0] + dd * max(0.0, np.dot(tip - cen[0], dd))
    return np.vstack([tip_on_axis, cen])


def _boundaries(sl, joints, crotch_blob, chain, neck_i, y_arm, F) -> dict:
    """Body-part boundaries to divide the images later: planes with a point and a normal."""
    out = {}
    c = sl.centroid[crotch_blob]
    out["crotch"] = {"point": c, "normal": UP, "blob": int(crotch_blob)}
    nb = chain[neck_i]
    out["neck"] = {"point": sl.centroid[nb], "normal": UP, "blob": int(nb)}
    for side in ("l", "r"):
        sh = joints[f"{side}_shoulder"]
        out[f"{side}_armpit"] = {"point": np.array([sh[0], y_arm, sh[2]]), "normal": UP}
        for joint, a, b in (("elbow", "shoulder", "wrist"), ("knee", "hip", "ankle"), ("wrist", "elbow", "hand_tip")):
            pa, pb = joints.get(f"{side}_{a}"), joints.get(f"{side}_{b}")
            if pa is None or pb is None:
                continue
            n = pb - pa
            out[f"{side}_{joint}"] = {"point": joints[f"{side}_{joint}"], "normal": n / np.linalg.norm(n)}
    return out


def skeleton_to_json(sk: Skeleton) -> dict:
    return {
        "joints": {k: [float(x) for x in v] for k, v in sk.joints.items()},
        "limbs": [list(l) for l in sk.limbs],
        "boundaries": {k: {kk: (vv.tolist() if isinstance(vv, np.ndarray) else vv) for kk, vv in v.items()}
                       for k, v in sk.boundaries.items()},
        "forward": sk.forward.tolist(),
        "height_m": float(sk.height),
    }


def joint_errors(joints: dict, truth: dict, names=EVAL_JOINTS) -> dict:
    """Euclidean error (metres) of each evaluation joint present in both."""
    return {k: float(np.linalg.norm(np.asarray(joints[k]) - np.asarray(truth[k]))) for k in names
            if k in joints and k in truth}

"""The body's parts in the tracked slices, and the limbs' centroid curves (paper section 3.1).

What :func:`avatar_steps.skeleton.fit_skeleton` reads the hull with: the lines fitted by total
least squares and the walks along a centroid curve; the central chain of blobs (torso and head)
and where the arms join it (the armpits); the pelvis's and the chest's cross-sections, which
give the body's facing and its left-right axis; and the arms: what remains of the hull once
legs, torso and head are taken away, each sliced again along its own main axis. Units: metres,
world frame, +Y up.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.errors import SkeletonError
from avatar_steps.hull import Grid
from avatar_steps.slicing import Slices

UP = np.array([0.0, 1.0, 0.0])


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


def path_index_after(path: np.ndarray, distance: float) -> int:
    """Index of the first polyline vertex beyond arc length ``distance``."""
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    return int(np.searchsorted(cum, distance, side="right"))


def at_height(c: np.ndarray, d: np.ndarray, y: float) -> np.ndarray:
    """Point of the line (c, d) at height y (its closest point to that height if it is flat)."""
    if abs(d[1]) > 0.25:
        return c + d * (y - c[1]) / d[1]
    return np.array([c[0], y, c[2]])


def split_point(path: np.ndarray, a: np.ndarray, b: np.ndarray, ratio: float) -> np.ndarray:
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


def per_slice_centroids(sl: Slices, blobs) -> np.ndarray:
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


def central_blob(sl: Slices, big, y, xz):
    j = np.argmin(np.abs(sl.centroid[:, 1] - y) + np.where(big, 0, 1e9))
    cands = [b for b in range(len(sl)) if big[b] and sl.index[b] == sl.index[j]]
    d = [np.hypot(*(sl.centroid[b, [0, 2]] - xz[[0, 2]])) for b in cands]
    return cands[int(np.argmin(d))]


def facing(sl: Slices, pelvis: int, foot_dir: np.ndarray) -> np.ndarray:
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


def central_chain(sl: Slices, big, start: int) -> list:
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


def armpit_height(sl, big, chain, y_crotch, y_floor, H):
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


def chest_left(sl, chest, Lv):
    """The chest's left-right axis (its cross-section's major axis), signed like ``Lv``."""
    phi = 0.5 * np.angle(np.sum(sl.area[chest] * np.exp(2j * sl.orientation[chest])))
    a = np.array([np.cos(phi), 0.0, np.sin(phi)])
    if np.mean(sl.eccentricity[chest]) < 0.3:
        a = Lv
    return a if np.dot(a, Lv) >= 0 else -a


def chest_centre(sl, chest):
    w = sl.area[chest]
    return (sl.centroid[chest] * w[:, None]).sum(0) / w.sum()


def arm_candidates(occ, grid, sl, leg_blobs, chain, chest, y_arm, neck_i):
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
    keep[:, j_arm : j_neck + 1, :] &= ~inside[:, None, :]
    return keep


def arm_components(mask, grid, min_volume, centre, left):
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
    vs3 = grid.voxel_size**3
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


def limb_curve(points: np.ndarray, grid: Grid, root: np.ndarray) -> np.ndarray:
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


class UnionFind:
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


def find_legs(sl: Slices, big, j_floor: int, y_floor: float, H: float, vs: float):
    """The crotch blob and the blobs of the two legs: parts standing on the floor, joined going up."""
    n = len(sl)
    uf = UnionFind(n)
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
    raise SkeletonError(
        "legs", "two legs standing on the floor that join at a crotch (the hull does not split into two legs)"
    )


def boundaries(sl, joints, crotch_blob, chain, neck_i, y_arm, F) -> dict:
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

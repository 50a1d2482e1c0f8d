"""Slices of the visual hull, their blobs and moments, and blob tracking (paper section 3.1).

The hull is cut along Y into XZ planes; every blob (8-connected within its
plane) of every slice gets its moments (area, centroid, orientation, ellipse
semi-axes, eccentricity), all at once by one labelling of the volume and one
pass of weighted bincounts (:func:`avatar_steps.moments.moments_of_points`).
Blobs are then tracked from the top slice down with the paper's two
criteria: centroids closer than a threshold, and no large change of area or
shape. Where continuity breaks (a blob starts, ends, splits, merges or changes
abruptly) the blob is marked as a candidate body-part boundary. Regions around
discontinuities whose blobs are elongated (a limb lying along the slice) are
sliced again along X and Z.

Units: metres, world frame (+Y up). Thresholds are in metres plus a multiple of
the voxel size, so that the stage behaves the same from 32^3 to 256^3.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avatar_steps.hull import Grid
from avatar_steps.moments import moments_of_points

AXES = {"x": 0, "y": 1, "z": 2}
# In-plane axes (u, v) of each slicing axis: Y slices are XZ planes.
PLANE_AXES = {"x": (2, 1), "y": (0, 2), "z": (0, 1)}


@dataclass
class Slices:
    """Blobs of a sliced volume, one row per blob (arrays of length n).

    ``labels`` is the volume with blob k + 1 where blob k lies (0 outside).
    ``centroid`` is the blob's centroid in world coordinates (metres),
    ``area`` in m^2, ``alpha``/``beta`` semi-axes in metres, ``orientation``
    radians from the plane's u axis towards v (u, v = ``PLANE_AXES[axis]``).
    """

    axis: str
    index: np.ndarray
    area: np.ndarray
    centroid: np.ndarray
    orientation: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    eccentricity: np.ndarray
    labels: np.ndarray
    track: np.ndarray = None
    events: list = field(default_factory=list)
    up: list = field(default_factory=list)  # blobs of the slice above that overlap (axis y)
    down: list = field(default_factory=list)  # blobs of the slice below that overlap

    def __len__(self):
        return len(self.index)


def slice_volume(occupancy: np.ndarray, grid: Grid, axis: str = "y", mask_offset=(0, 0, 0)) -> Slices:
    """Cut ``occupancy`` into planes normal to ``axis`` and measure every blob.

    ``mask_offset`` is the voxel index of ``occupancy[0, 0, 0]`` in ``grid``
    (for a sub-volume).
    """
    from scipy.ndimage import label

    a = AXES[axis]
    s = np.zeros((3, 3, 3), bool)
    sl = [slice(None)] * 3
    sl[a] = 1
    s[tuple(sl)] = True
    labels, n = label(occupancy, structure=s)
    idx = np.nonzero(labels)
    lab = labels[idx]
    coords = [grid.origin[k] + (idx[k] + mask_offset[k] + 0.5) * grid.voxel_size for k in range(3)]
    ua, va = PLANE_AXES[axis]
    m = moments_of_points(lab, coords[ua], coords[va], n)
    count = m["area"]
    index = np.rint(np.bincount(lab, idx[a] + mask_offset[a], n + 1)[1:] / np.maximum(count, 1)).astype(int)
    centroid = np.zeros((n, 3))
    centroid[:, ua] = m["cx"]
    centroid[:, va] = m["cy"]
    centroid[:, a] = grid.origin[a] + (index + 0.5) * grid.voxel_size
    return Slices(
        axis, index, count * grid.voxel_size**2, centroid, m["phi"], m["alpha"], m["beta"], m["eccentricity"], labels
    )


@dataclass(frozen=True)
class TrackParams:
    """Continuity thresholds: metres plus multiples of the voxel size."""

    distance_m: float = 0.03
    distance_voxels: float = 2.5
    area_ratio: float = 0.4  # |dA| <= area_ratio * max(A) + area_voxels * vs^2
    area_voxels: float = 6.0
    shape_ratio: float = 0.35  # |d alpha| <= shape_ratio * max(alpha) + shape_voxels * vs
    shape_voxels: float = 1.5
    min_area_m2: float = 4e-4  # blobs smaller than this and min_area_voxels * vs^2 are specks
    min_area_voxels: float = 0.99


def track_blobs(sl: Slices, voxel_size: float, params: TrackParams = TrackParams()) -> Slices:
    """Track Y-slice blobs from the top down; mark discontinuities (in place, returned).

    Each blob gets ``track`` (an id shared along a continuous body part) and
    ``events``: a list of ``start`` (nothing above overlaps it), ``end``
    (nothing below), ``split`` (its blob above overlaps several blobs here),
    ``merge`` (it overlaps several blobs above) and ``change`` (one-to-one, but
    the centroid moves or the area or shape changes too much).
    """
    n = len(sl)
    a = AXES[sl.axis]
    lab = np.moveaxis(sl.labels, a, 0)  # [slice, ...]
    # Blobs of neighbouring slices touch when voxels of both are 26-neighbours (the in-plane
    # 8-neighbourhood as well as straight above): a one-voxel-thin limb stepping sideways
    # at a coarse resolution stays one part.
    codes = []
    pad = np.pad(lab, ((0, 0), (1, 1), (1, 1)))
    upper = lab[1:]
    for du in (-1, 0, 1):
        for dv in (-1, 0, 1):
            lower = pad[:-1, 1 + du : pad.shape[1] - 1 + du, 1 + dv : pad.shape[2] - 1 + dv]
            both = (upper > 0) & (lower > 0)
            codes.append(upper[both].astype(np.int64) * (n + 1) + lower[both])
    pairs = np.unique(np.concatenate(codes))
    up = [[] for _ in range(n)]
    down = [[] for _ in range(n)]
    for code in pairs.tolist():
        u, d = divmod(code, n + 1)
        down[u - 1].append(d - 1)
        up[d - 1].append(u - 1)
    # Specks (a voxel or two of hull noise) neither start parts nor split or merge them.
    speck = sl.area < max(params.min_area_m2, params.min_area_voxels * voxel_size**2)
    up = [[p for p in ps if not speck[p]] for ps in up]
    down = [[d for d in ds if not speck[d]] for ds in down]
    track = np.full(n, -1)
    events = [[] for _ in range(n)]
    dmax = params.distance_m + params.distance_voxels * voxel_size
    ua, va = PLANE_AXES[sl.axis]
    next_track = 0
    for b in np.argsort(-sl.index, kind="stable").tolist():  # top slice first
        if speck[b]:
            events[b].append("speck")
            continue
        preds = up[b]
        if not preds:
            events[b].append("start")
        elif len(preds) >= 2:
            events[b].append("merge")
        elif len(down[preds[0]]) >= 2:
            events[b].append("split")
        else:
            p = preds[0]
            dist = np.hypot(*(sl.centroid[b, [ua, va]] - sl.centroid[p, [ua, va]]))
            da = abs(sl.area[b] - sl.area[p])
            dal = abs(sl.alpha[b] - sl.alpha[p])
            ok = (
                dist <= dmax
                and da <= params.area_ratio * max(sl.area[b], sl.area[p]) + params.area_voxels * voxel_size**2
                and dal <= params.shape_ratio * max(sl.alpha[b], sl.alpha[p]) + params.shape_voxels * voxel_size
            )
            if ok:
                track[b] = track[p]
                continue
            events[b].append("change")
        track[b] = next_track
        next_track += 1
    for b in range(n):
        if not down[b] and not speck[b]:
            events[b].append("end")
    sl.track, sl.events, sl.up, sl.down = track, events, up, down
    return sl


def reslice_discontinuities(occupancy: np.ndarray, grid: Grid, sl: Slices, margin_m: float = 0.08) -> list:
    """Slice again along X and Z around discontinuities whose blob is elongated.

    A limb lying in a Y slice (an arm held out) shows as one long blob; cut
    across it instead. Returns a list of :class:`Slices` (axis x or z) of the
    sub-volumes, each with ``mask_offset`` applied (world centroids).
    """
    out = []
    vs = grid.voxel_size
    m = int(np.ceil(margin_m / vs))
    seen = set()
    for b in range(len(sl)):
        ev = set(sl.events[b]) & {"split", "merge", "change"}
        if not ev or not (sl.alpha[b] > 2.0 * sl.beta[b] and sl.alpha[b] > 0.12):
            continue
        j = int(sl.index[b])
        key = j // max(m, 1)
        if key in seen:
            continue
        seen.add(key)
        j0, j1 = max(0, j - m), min(occupancy.shape[1], j + m + 1)
        sub = occupancy[:, j0:j1, :]
        for axis in ("x", "z"):
            out.append(slice_volume(sub, grid, axis, mask_offset=(0, j0, 0)))
    return out


def slices_to_json(sl: Slices, extra: list = ()) -> dict:
    """``slices.json``: one record per blob (docs/conventions.md)."""

    def rows(s: Slices, tracked: bool):
        for k in range(len(s)):
            ev = s.events[k] if tracked and s.events else []
            yield {
                "axis": s.axis,
                "index": int(s.index[k]),
                "area": float(s.area[k]),
                "centroid": [float(c) for c in s.centroid[k]],
                "orientation": float(s.orientation[k]),
                "alpha": float(s.alpha[k]),
                "beta": float(s.beta[k]),
                "eccentricity": float(s.eccentricity[k]),
                "track": int(s.track[k]) if tracked and s.track is not None else -1,
                "discontinuity": bool(set(ev) - {"end"} - ({"start"} if False else set())) if ev else False,
                "events": list(ev),
            }

    blobs = list(rows(sl, True))
    for s in extra:
        blobs.extend(rows(s, False))
    return {
        "units": "metres; orientation in radians from the plane's first axis (y: x->z, x: z->y, z: x->y)",
        "blobs": blobs,
    }

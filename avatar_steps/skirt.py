"""The fit method's skirt layer: one surface bridging the legs, where a garment joins them.

A skirt, a dress or a coat's skirts join the legs below the crotch; the body model's two legs
cannot (its topology has no surface between them), and its free-form layer only stretches the legs
towards the garment's outline. Where the silhouettes say the legs are bridged, this layer adds
a tube from just above the crotch down to the hem, and hides the body's surface inside it.
The crotch is the fitted body's; the bridge is where the legs' midpoint below it projects
inside every mask.

The tube's cross-section at each height is the visual hull's own, computed exactly from the
masks in that horizontal plane (each mask mapped by its plane homography onto a 2 mm grid, all
of them intersected), rather than from the voxel hull. With few views that section is a polygon
whose corners stand off the garment; the layer replaces it by the quadratic B-spline with the
same control polygon (Chaikin's corner cutting), which touches each side at its middle, tangent
to it: a side is a silhouette's tangent line, so the curve keeps to every silhouette while its
corners come in.

Frames: world, metres, +Y up (docs/conventions.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RING_M = 0.015  # the rings' spacing
SECTORS = 64  # vertices per ring
CELL_M = 0.002  # the cross-section's grid
HALF_M = 0.5  # the cross-section's window about the legs' midpoint, each way
GAP_M = 0.025  # a bridge: somewhere the bridged midpoint stands this far outside both legs
LENGTH_M = 0.08  # and the bridge reaches this far below the crotch
LEGS = (("l_hip", "l_knee", "l_ankle"), ("r_hip", "r_knee", "r_ankle"))
# Views along the same axis (opposite, or within AXIS_DEG) bound a section by parallel sides: a
# ring of 4 views 90 degrees apart gives 2 axes, a parallelogram whose corners stand off by up
# to 41 % of a round garment's radius, and arms near the garment add ghost regions to it. On
# the population's calibration half at 4 views the layer made 7 of 9 skirts and dresses worse.
AXES = 3
AXIS_DEG = 20.0


@dataclass
class Layer:
    """The skirt layer: its vertices (n, 3), its faces (f, 3) over them, and the body vertices
    it hides (a bool mask over the body's vertices)."""

    vertices: np.ndarray
    faces: np.ndarray
    hidden: np.ndarray


def leg_axis_at(joints: dict, names, y: float) -> np.ndarray | None:
    """The point at height ``y`` of a leg's axis (hip -> knee -> ankle), or None below the ankle."""
    P = [np.asarray(joints[n], float) for n in names]
    for a, b in zip(P, P[1:]):
        if a[1] >= y >= b[1] and a[1] > b[1]:
            return a + (b - a) * (a[1] - y) / (a[1] - b[1])
    return None


def legs_midpoint(joints: dict, y: float) -> np.ndarray | None:
    """The midpoint at height ``y`` of the two legs' axes (None where either leg has ended)."""
    p = [leg_axis_at(joints, names, y) for names in LEGS]
    return None if p[0] is None or p[1] is None else (p[0] + p[1]) / 2


def _inside(cameras, images, X: np.ndarray) -> np.ndarray:
    """(n,) bool: each point of X (n, 3) projects inside the image of every view."""
    ok = np.ones(len(X), bool)
    for cam, m in zip(cameras, images):
        uv, z = cam.project(X)
        p = np.round(uv).astype(int)
        inb = (z > 0) & (p[:, 0] >= 0) & (p[:, 0] < m.shape[1]) & (p[:, 1] >= 0) & (p[:, 1] < m.shape[0])
        hit = np.zeros(len(X), bool)
        hit[inb] = m[p[inb, 1], p[inb, 0]]
        ok &= hit
    return ok


def crotch_height(body_V, joints: dict, slab_m: float = 0.01) -> float:
    """The crotch's height: the lowest body vertex near the plane midway between the legs (within
    ``slab_m`` of it, between the knees and the hips). Thighs that touch below it count as body."""
    u = np.asarray(joints["l_hip"], float) - np.asarray(joints["r_hip"], float)
    u[1] = 0.0
    u /= np.linalg.norm(u)
    lo = max(joints["l_knee"][1], joints["r_knee"][1])
    top = min(joints["l_hip"][1], joints["r_hip"][1])
    P = body_V[(body_V[:, 1] > lo) & (body_V[:, 1] < top)]
    mids = np.array([legs_midpoint(joints, y) for y in P[:, 1]])
    near = np.abs((P - mids) @ u) < slab_m
    return float(P[near, 1].min()) if near.any() else top


def bridged_span(body_V, joints: dict, cameras, masks) -> tuple[float, float] | None:
    """(y of the crotch, y of the hem) where the silhouettes bridge the legs, or None.

    Below the crotch (:func:`crotch_height`) the legs' midpoint is bridged while it stays
    inside every mask. A bridge counts when it reaches ``LENGTH_M`` below the crotch and
    somewhere stands ``GAP_M`` from the body: trousers leave the views a gap between the legs.
    """
    from scipy.spatial import cKDTree

    crotch = crotch_height(body_V, joints)
    ys = np.arange(crotch, min(joints["l_ankle"][1], joints["r_ankle"][1]), -RING_M / 3)
    M = [legs_midpoint(joints, y) for y in ys]
    n = next((k for k, m in enumerate(M) if m is None), len(M))
    if n < 2:
        return None
    ys, M = ys[:n], np.array(M[:n])
    off = np.flatnonzero(~_inside(cameras, masks, M))
    h = (off[0] if len(off) else n) - 1
    if h < 0 or ys[0] - ys[h] < LENGTH_M or cKDTree(body_V).query(M[: h + 1])[0].max() < GAP_M:
        return None
    return float(ys[0]), float(ys[h])


def cross_section(cameras, masks, y: float, centre: np.ndarray) -> np.ndarray | None:
    """The visual hull's section at height ``y`` about ``centre``: (m, 2) (x, z) of its convex
    outline, counter-clockwise, or None when ``centre`` is outside it."""
    import cv2

    n = int(round(2 * HALF_M / CELL_M))
    x0, z0 = centre[0] - HALF_M, centre[2] - HALF_M
    A = np.array([[1.0, 0, 0], [0, 0, y], [0, 1.0, 0], [0, 0, 1.0]])  # (x, z, 1) -> (x, y, z, 1)
    G = np.array([[CELL_M, 0, x0], [0, CELL_M, z0], [0, 0, 1.0]])  # grid (col, row, 1) -> (x, z, 1)
    inside = np.ones((n, n), bool)
    for cam, m in zip(cameras, masks):
        H = cam.plane_homography(A) @ G
        w = cv2.warpPerspective(
            m.astype(np.uint8) * 255, H, (n, n), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=0
        )
        inside &= w >= 128
    _, lab = cv2.connectedComponents(inside.astype(np.uint8), connectivity=4)
    c = lab[n // 2, n // 2]
    if c == 0:
        return None
    cs, _ = cv2.findContours((lab == c).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    hull = cv2.convexHull(max(cs, key=len))
    poly = cv2.approxPolyDP(hull, 1.5, True)[:, 0].astype(float)
    return np.c_[x0 + poly[:, 0] * CELL_M, z0 + poly[:, 1] * CELL_M]


def corner_cut(poly: np.ndarray, rounds: int = 5) -> np.ndarray:
    """Chaikin's corner cutting of a closed polygon: tends to the quadratic B-spline of it,
    which touches each side at its midpoint."""
    P = np.asarray(poly, float)
    for _ in range(rounds):
        Q = np.roll(P, -1, axis=0)
        P = np.stack([0.75 * P + 0.25 * Q, 0.25 * P + 0.75 * Q], axis=1).reshape(-1, 2)
    return P


def radii(curve: np.ndarray, centre_xz: np.ndarray, sectors: int = SECTORS) -> np.ndarray:
    """(sectors,) distance from ``centre_xz`` to a closed star-shaped curve at equal angles."""
    d = curve - centre_xz
    a, r = np.arctan2(d[:, 1], d[:, 0]), np.hypot(d[:, 0], d[:, 1])
    o = np.argsort(a)
    a, r = a[o], r[o]
    a, r = np.r_[a[-1] - 2 * np.pi, a, a[0] + 2 * np.pi], np.r_[r[-1], r, r[0]]
    return np.interp(np.linspace(-np.pi, np.pi, sectors, endpoint=False), a, r)


def tube_faces(rings: int, sectors: int = SECTORS) -> np.ndarray:
    """Triangles of a tube of ``rings`` rings of ``sectors`` vertices, ring k at rows k*sectors."""
    k, j = np.meshgrid(np.arange(rings - 1), np.arange(sectors), indexing="ij")
    a, b = k * sectors + j, k * sectors + (j + 1) % sectors
    c, d = a + sectors, b + sectors
    return np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])


def view_axes(cameras, centre: np.ndarray, tol_deg: float = AXIS_DEG) -> int:
    """How many distinct horizontal axes the views look along at ``centre`` (directions modulo
    180 degrees, those within ``tol_deg`` of one another counted once)."""
    d = np.array([np.asarray(centre, float) - c.center for c in cameras])
    a = np.sort(np.degrees(np.arctan2(d[:, 2], d[:, 0])) % 180.0)
    axes, first = 1, a[0]
    for x in a[1:]:
        if x - first > tol_deg and (a[0] + 180.0) - x > tol_deg:  # nor the first axis, turned
            axes, first = axes + 1, x
    return axes


def skirt_layer(V, body_V, joints: dict, cameras, masks, parts=None) -> Layer | None:
    """The skirt layer of an avatar, or None where the silhouettes do not bridge the legs, or
    where the views look along fewer than ``AXES`` axes (too loose a section to shape it).

    Parameters
    ----------
    V : (N, 3) the avatar's vertices (after the free-form layer).
    body_V : (N, 3) the fitted body (before the free-form layer), which says where the crotch is.
    joints : the fitted body's HAnim joints (world, metres).
    cameras, masks : the views (masks (H, W) bool).
    parts : (N,) index into :data:`avatar_steps.body.PARTS` of each vertex, or None: then only
        the torso's and the legs' vertices are hidden inside the layer (a hand against a skirt
        stays).
    """
    if view_axes(cameras, legs_midpoint(joints, min(joints["l_hip"][1], joints["r_hip"][1]))) < AXES:
        return None
    span = bridged_span(body_V, joints, cameras, masks)
    if span is None:
        return None
    crotch, hem = span
    ys = np.arange(crotch + 2 * RING_M, hem - 1e-9, -RING_M)
    ang = np.linspace(-np.pi, np.pi, SECTORS, endpoint=False)
    R, C = [], []
    for y in ys:
        c = legs_midpoint(joints, min(y, crotch))
        poly = cross_section(cameras, masks, y, c)
        if poly is None or len(poly) < 3:
            return None
        R.append(radii(corner_cut(poly), c[[0, 2]]))
        C.append([c[0], y, c[2]])
    R, C = np.array(R), np.array(C)
    X = C[:, None, :] + R[..., None] * np.stack([np.cos(ang), np.zeros_like(ang), np.sin(ang)], -1)[None]
    faces = tube_faces(len(ys))
    P = X.reshape(-1, 3)
    t = faces[len(faces) // 4]
    nrm = np.cross(P[t[1]] - P[t[0]], P[t[2]] - P[t[0]])
    if np.dot(nrm, P[t[0]] - C[len(ys) // 4]) < 0:  # outwards
        faces = faces[:, ::-1]
    hidden = _hidden(V, ys, C, R)
    if parts is not None:
        from avatar_steps.body import PARTS

        legs = [PARTS.index(p) for p in ("torso", "l_thigh", "r_thigh", "l_shin", "r_shin", "l_foot", "r_foot")]
        hidden &= np.isin(parts, legs)
    return Layer(P, faces, hidden)


def _hidden(V, ys, C, R, margin: float = 0.003) -> np.ndarray:
    """Vertices of V inside the tube (by more than ``margin``)."""
    inside = np.zeros(len(V), bool)
    band = (V[:, 1] <= ys[0]) & (V[:, 1] >= ys[-1])
    P = V[band]
    k = np.interp(P[:, 1], ys[::-1], np.arange(len(ys))[::-1])
    k0 = np.clip(np.floor(k).astype(int), 0, len(ys) - 1)
    k1, f = np.minimum(k0 + 1, len(ys) - 1), k - np.floor(k)
    c = C[k0] * (1 - f)[:, None] + C[k1] * f[:, None]
    d = P - c
    s = (np.arctan2(d[:, 2], d[:, 0]) + np.pi) / (2 * np.pi) * SECTORS
    j0 = np.floor(s).astype(int) % SECTORS
    j1, g = (j0 + 1) % SECTORS, s - np.floor(s)
    r = (R[k0, j0] * (1 - g) + R[k0, j1] * g) * (1 - f) + (R[k1, j0] * (1 - g) + R[k1, j1] * g) * f
    inside[np.flatnonzero(band)] = np.hypot(d[:, 0], d[:, 2]) < r - margin
    return inside


def with_layer(V, F, layer: Layer | None) -> tuple[np.ndarray, np.ndarray]:
    """The avatar's vertices and faces with the layer: its vertices appended after the body's,
    the body's faces inside it left out (their vertices stay, unused, so that the body's
    vertex order, weights and parts are kept)."""
    if layer is None:
        return V, F
    keep = ~layer.hidden[F].all(axis=1)
    return np.vstack([V, layer.vertices]), np.vstack([F[keep], layer.faces + len(V)])


def layer_parts(parts: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Body part labels for every vertex of an avatar whose first ``len(parts)`` vertices are the
    body's: a layer's vertex takes its nearest body vertex's part."""
    n = len(parts)
    if len(V) == n:
        return parts
    from scipy.spatial import cKDTree

    _, near = cKDTree(V[:n]).query(V[n:])
    return np.r_[parts, parts[near]]


def layer_weights(layer_V, body_V, body_joints, body_weights, joints: dict, joint_names, rise_m: float = 0.15):
    """Skinning of the layer's vertices (n, 3), as :func:`avatar_steps.export.skin_weights`:
    (joints (n, 4) uint16, weights (n, 4) float32).

    A vertex follows the two hips, the left as far as it stands towards the left leg's axis
    (a smoothstep between the axes), and at the top, over ``rise_m``, it blends into the body's
    own weights about the crotch (the mean of the 32 body vertices nearest to the top ring's
    centre: one blend for the whole ring, so that no two neighbours follow different legs).
    """
    from scipy.spatial import cKDTree

    n = len(layer_V)
    top_ring = layer_V[layer_V[:, 1] >= layer_V[:, 1].max() - 1e-9]
    _, near = cKDTree(body_V).query(top_ring.mean(axis=0), k=min(32, len(body_V)))
    pelvis = np.zeros(len(joint_names))
    np.add.at(pelvis, body_joints[np.atleast_1d(near)].astype(int).ravel(), body_weights[np.atleast_1d(near)].ravel())
    W = np.repeat((pelvis / pelvis.sum())[None], n, axis=0)
    lo = min(joints["l_ankle"][1], joints["r_ankle"][1])
    hi = min(joints["l_hip"][1], joints["r_hip"][1])
    L = np.array([leg_axis_at(joints, LEGS[0], float(np.clip(y, lo, hi))) for y in layer_V[:, 1]])
    Rr = np.array([leg_axis_at(joints, LEGS[1], float(np.clip(y, lo, hi))) for y in layer_V[:, 1]])
    u = np.asarray(joints["l_hip"], float) - np.asarray(joints["r_hip"], float)
    u[1] = 0.0
    u /= np.linalg.norm(u)
    s = np.clip(((layer_V - Rr) @ u) / np.maximum((L - Rr) @ u, 1e-6), 0, 1)
    s = s * s * (3 - 2 * s)
    legs = np.zeros_like(W)
    legs[:, joint_names.index("l_hip")], legs[:, joint_names.index("r_hip")] = s, 1 - s
    t = np.clip((layer_V[:, 1].max() - layer_V[:, 1]) / rise_m, 0, 1)[:, None]
    W = (1 - t) * W + t * legs
    top = np.argsort(-W, axis=1)[:, :4]
    w = np.take_along_axis(W, top, axis=1)
    w = (w / np.maximum(w.sum(axis=1, keepdims=True), 1e-12)).astype(np.float32)
    top[w == 0] = 0
    return top.astype(np.uint16), w

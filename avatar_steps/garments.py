"""Clothes and hair as geometry over a posed body (a spec's ``subject.garments``).

Each garment covers part of the body's surface (by body part, cut by planes: hems by height,
sleeves, necklines and trouser hems across the limb's axis) with its thickness. The posed body
is voxelised (4 mm); each voxel outside it learns its nearest body voxel (a Euclidean distance
transform), whose cover gives the voxel's thickness and garment, and its distance to the body
(exact near the garment's surface), and is clothing where that distance is within the
thickness. Skirts and a coat's hem bridge the legs (per slice, the convex hull of their
cross-sections, grown by the thickness), hair is the head's convex hull grown by the cap above
a hairline, a bun a ball, a ponytail a chain of capsules, long hair the back of the head's
outline hanging down. Marching cubes on the union of these soft occupancies gives the clothed
outer surface, closed and free of self-intersections by construction; each of its vertices
carries its garment (``skin`` where none covers the body), its body part and its colour.
docs/method.md, "Clothed subjects".
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from avatar_steps import body as body_mod
from avatar_steps import garment_solids as gs
from avatar_steps.errors import require

# Kinds, from the innermost layer out: where two garments cover the same skin, the later one
# is seen (and its label wins), standing off at least 2 mm beyond the one beneath.
KINDS = ("shoes", "trousers", "skirt", "dress", "shirt", "jacket", "hair")
DEFAULT_COLORS = {
    "shoes": [35, 30, 25],
    "trousers": [45, 55, 90],
    "skirt": [120, 40, 60],
    "dress": [60, 110, 90],
    "shirt": [200, 200, 190],
    "jacket": [90, 70, 50],
    "hair": [50, 35, 25],
}
DEFAULTS = {
    "shoes": {"thickness_m": 0.015},
    "trousers": {"thickness_m": 0.01, "flare_m": 0.0},
    "skirt": {"thickness_m": 0.01, "hem_height_m": 0.45},
    "dress": {"thickness_m": 0.01, "hem_height_m": 0.3, "sleeves": "none"},
    "shirt": {"thickness_m": 0.01, "hem_m": 0.0, "sleeves": "short"},
    "jacket": {"thickness_m": 0.03, "hem_m": 0.05, "sleeves": "long"},
    "hair": {"cap_m": 0.015, "long_m": 0.0},
}
VOXEL_M = 0.004  # the grid of the construction
LAYER_GAP_M = 0.002
SKIN_M = 0.001  # uncovered skin stands off by a little too: the body's finest parts stay inside
LEG_PARTS = ("l_thigh", "r_thigh", "l_shin", "r_shin")


def parse_garments(items, path, field: str = "subject.garments") -> list:
    """The spec's garments (validated by the schema) with their defaults, one per kind,
    ordered inside out (:data:`KINDS`)."""
    out, seen = [], {}
    for i, g in enumerate(items or []):
        kind = g["kind"]
        require(
            kind not in seen, path, f"{field}[{i}].kind", f"one garment per kind ('{kind}' is [{seen.get(kind)}] too)"
        )
        seen[kind] = i
        out.append({"kind": kind, "color": list(DEFAULT_COLORS[kind]), "texture": 0.04, **DEFAULTS[kind], **g})
    return sorted(out, key=lambda d: KINDS.index(d["kind"]))


@dataclass
class Clothed:
    """The clothed outer surface of a body, world metres (the body's frame, before any lift).

    Attributes
    ----------
    vertices : (n, 3) float; faces : (m, 3) int64, outward
    colors : (n, 3) float 0..1
    garment : (n,) int index into ``names`` (``names[0]`` is ``skin``)
    names : list of the labels: ``skin`` then the garments' kinds, inside out
    parts : (n,) int index into :data:`body.PARTS` of the nearest body vertex
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    garment: np.ndarray
    names: list
    parts: np.ndarray


@lru_cache(maxsize=1)
def main_component() -> np.ndarray:
    """(N,) bool: the vertices of the body mesh's largest connected piece (not the eyes, tongue)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = body_mod.rig().faces
    n = int(f.max()) + 1
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    _, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    return lab == np.bincount(lab).argmax()


def body_levels(b: body_mod.Body) -> dict:
    """Heights and directions the garments are placed by: ``crotch`` (the torso's lowest point),
    ``waist`` (halfway from the hips to vl1), the knees, ankles, skull base and head top, and
    ``forward`` (horizontal unit vector from the skull base towards the eyes)."""
    J, P = b.joints, body_mod.PARTS
    main = main_component()
    torso = b.vertices[main & (b.parts == P.index("torso"))]
    hip = float(J["HumanoidRoot"][1])
    fwd = b.vertices[~main].mean(axis=0) - J["skullbase"]
    fwd[1] = 0.0
    if np.linalg.norm(fwd) < 1e-6:
        fwd = np.array([0.0, 0.0, 1.0])
    return {
        "crotch": float(torso[:, 1].min()),
        "waist": hip + 0.5 * (float(J["vl1"][1]) - hip),
        "skullbase": float(J["skullbase"][1]),
        "head_top": float(J["head_top"][1]),
        "forward": fwd / np.linalg.norm(fwd),
    }


def _parts_mask(parts: np.ndarray, names) -> np.ndarray:
    table = np.zeros(len(body_mod.PARTS), bool)
    table[[body_mod.PARTS.index(n) for n in names]] = True
    return table[parts]


def head_frame(b: body_mod.Body, lv: dict) -> dict:
    """The head's vertices (bool (N,)), its height ``H`` (skull base to top) and the skull's
    centre (the middle of the head's extent above 0.45 H, forward and sideways)."""
    V = b.vertices
    head = _parts_mask(b.parts, ["head"]) & main_component()
    H = lv["head_top"] - lv["skullbase"]
    f = lv["forward"]
    s = np.cross([0.0, 1.0, 0.0], f)
    top = V[head & (V[:, 1] > lv["skullbase"] + 0.45 * H)]
    a, lat = top @ f, top @ s
    c = f * 0.5 * (a.min() + a.max()) + s * 0.5 * (lat.min() + lat.max())
    c[1] = lv["skullbase"]
    return {"mask": head, "H": H, "centre": c, "side": s}


# The hairline: its height above the skull base (in head heights) by the azimuth around the
# skull's axis (0 the face, 1 the back of the head), with the ears free or covered.
HAIRLINE_AZIMUTH = [0.0, 0.3, 0.5, 0.62, 0.8, 1.0]
HAIRLINE = {"free": [0.8, 0.72, 0.45, 0.42, 0.0, -0.1], "covered": [0.8, 0.72, 0.0, -0.05, -0.1, -0.1]}


def hair_region(points: np.ndarray, lv: dict, hf: dict, ears: str, voxel: float) -> np.ndarray:
    """Soft (0..1) share of each point above the hairline."""
    d = points - hf["centre"]
    az = np.arctan2(np.abs(d @ hf["side"]), d @ lv["forward"]) / np.pi
    thr = np.interp(az, HAIRLINE_AZIMUTH, HAIRLINE[ears]) * hf["H"]
    return gs.ramp((thr - d[:, 1]) / voxel)


# Where the garments end, metres: sleeves and trousers short of the wrist and ankle joints,
# the neckline below the neck's base, shoes up over the ankle.
CUFF_M, NECKLINE_M, TROUSER_HEM_M, SHOE_TOP_M = 0.015, 0.015, 0.015, 0.03


def _axis(J: dict, a: str, b: str) -> np.ndarray:
    d = np.asarray(J[b], float) - np.asarray(J[a], float)
    return d / max(np.linalg.norm(d), 1e-9)


def cover(P: np.ndarray, parts: np.ndarray, J: dict, lv: dict, garments: list):
    """For points ``P`` (n, 3) on the body in body parts ``parts``: the thickness (m) of clothing
    over each and its label (index into ``["skin"] + kinds``), the garments applied inside out
    (hair is a solid of its own). The garments end at planes (hems by height, sleeves, neckline
    and trouser hems across the limb's axis), so that their edges run straight across the parts."""
    y = P[:, 1]
    thick = np.zeros(len(P))
    label = np.zeros(len(P), np.int64)
    legs, torso = _parts_mask(parts, LEG_PARTS), _parts_mask(parts, ["torso"])

    memo = {}

    def along(side, a, b):  # (P - joint a) . unit(a -> b)
        if (side, a, b) not in memo:
            u = _axis(J, f"{side}_{a}", f"{side}_{b}")
            memo[side, a, b] = P @ u - float(np.dot(J[f"{side}_{a}"], u))
        return memo[side, a, b]

    for li, g in enumerate(garments, start=1):
        kind, t = g["kind"], np.full(len(P), float(g.get("thickness_m", 0.0)))
        if kind in ("shirt", "jacket", "dress"):
            u = _axis(J, "vc7", "skullbase")
            sel = torso & (P @ u - float(np.dot(J["vc7"], u)) < -NECKLINE_M)
            for side in ("l", "r"):
                upper, fore = _parts_mask(parts, [f"{side}_upperarm"]), _parts_mask(parts, [f"{side}_forearm"])
                u = along(side, "shoulder", "elbow")
                if g["sleeves"] == "none":
                    sel &= ~(torso & (u > -CUFF_M))
                elif g["sleeves"] == "short":
                    sel |= upper & (u < 0.55 * np.linalg.norm(J[f"{side}_elbow"] - J[f"{side}_shoulder"]))
                else:
                    sel |= upper | (fore & (along(side, "wrist", "elbow") > CUFF_M))
            if kind == "dress":
                sel |= legs & (y > g["hem_height_m"])
            else:
                hem = lv["crotch"] - float(g["hem_m"])
                sel = (sel & ~(torso & (y < hem))) | (legs & (y > hem))
        elif kind in ("trousers", "skirt"):
            sel = torso & (y < lv["waist"])
            if kind == "skirt":
                sel |= legs & (y > g["hem_height_m"])
            for side in ("l", "r") if kind == "trousers" else ():
                leg = _parts_mask(parts, [f"{side}_thigh", f"{side}_shin"])
                sel |= leg & (along(side, "ankle", "knee") > TROUSER_HEM_M)
                # Flared: thicker from the knee down, linearly to flare_m at the ankle.
                k, a = float(J[f"{side}_knee"][1]), float(J[f"{side}_ankle"][1])
                t[leg] += float(g["flare_m"]) * np.clip((k - y[leg]) / (k - a), 0, 1)
        elif kind == "shoes":
            sel = _parts_mask(parts, ["l_foot", "r_foot"])
            for side in ("l", "r"):
                sel |= _parts_mask(parts, [f"{side}_shin"]) & (along(side, "ankle", "knee") < SHOE_TOP_M)
        else:  # hair: a solid over the head (_extras)
            continue
        prev = thick[sel]
        thick[sel] = np.maximum(t[sel], np.where(prev > 0, prev + LAYER_GAP_M, 0.0))
        label[sel] = li
    return np.maximum(thick, SKIN_M), label


def max_thickness(garments: list) -> float:
    """The thickest any garment stands off the body (m), flares included."""
    return max(
        [float(g.get("thickness_m", 0)) + float(g.get("flare_m", 0)) + LAYER_GAP_M * len(garments) for g in garments]
        + [0.0]
    )


def _extras(b: body_mod.Body, garments: list, lv: dict) -> list:
    """The solids beyond the thickness band, ``(label, kind, data)``: ``hulls`` (per slice, the
    convex hull of the cross-sections of some body parts: y0, y1, thickness, parts),
    ``capsules`` (centres, radii), ``outline`` (points (m, 3) whose X-Z hull hangs from y1 down
    to y0, grown: points, y0, y1, grow) and ``cap`` (the head's convex hull grown by the cap
    above the hairline: points, cap, ears)."""
    out = []
    f = lv["forward"]
    V = b.vertices
    for li, g in enumerate(garments, start=1):
        kind = g["kind"]
        if kind in ("skirt", "dress"):
            out.append((li, "hulls", (g["hem_height_m"], lv["waist"], g["thickness_m"], LEG_PARTS + ("torso",))))
        elif kind in ("jacket", "shirt") and g["hem_m"] > 0:
            out.append(
                (li, "hulls", (lv["crotch"] - g["hem_m"], lv["waist"], g["thickness_m"], LEG_PARTS + ("torso",)))
            )
        elif kind == "hair":
            hf = head_frame(b, lv)
            head, H = hf["mask"], hf["H"]
            cap = float(g["cap_m"])
            out.append((li, "cap", (V[head], cap, g.get("ears", "free"), hf)))
            # The back of the head at 0.6 of its height: where a bun sits and a ponytail starts.
            band = head & (np.abs(V[:, 1] - (lv["skullbase"] + 0.6 * H)) < 0.015)
            back = V[band][np.argmin(V[band] @ f)]
            if g.get("bun"):
                r = float(g["bun"]["radius_m"])
                out.append((li, "capsules", (np.array([back - f * (cap + 0.6 * r)]), np.array([r]))))
            if g.get("ponytail"):
                r, length = float(g["ponytail"].get("radius_m", 0.03)), float(g["ponytail"]["length_m"])
                d = np.array([0.0, -1.0, 0.0]) - 0.35 * f
                d /= np.linalg.norm(d)
                s = np.linspace(0, 1, 7)[:, None]
                centres = back - f * (cap + 0.5 * r) + length * s * d - f * 0.04 * length * np.sin(np.pi * s)
                out.append((li, "capsules", (centres, r * (1.0 - 0.45 * s.ravel()))))
            if g.get("long_m", 0) > 0:
                yr = lv["skullbase"] + 0.5 * H
                ring = head & (np.abs(V[:, 1] - yr) < 0.02) & ((V - hf["centre"]) @ f < -0.025)
                out.append((li, "outline", (V[ring], lv["skullbase"] - float(g["long_m"]), yr, cap)))
    return out


# The groups of body parts whose boxes the distance transform runs in (docs in gs.nearest_inside).
GROUPS = (("head", "neck"), ("torso",)) + tuple(
    (f"{s}_{a}",) + b
    for s in "lr"
    for a, b in (("upperarm", ()), ("forearm", (f"{s}_hand",)), ("thigh", ()), ("shin", (f"{s}_foot",)))
)


@lru_cache(maxsize=1)
def _mesh():
    """The rig's faces of its main piece and of the rest (eyes, tongue: closed pieces of their
    own, inside or against the main one, voxelised apart)."""
    in_main = main_component()[body_mod.rig().faces].all(axis=1)
    return body_mod.rig().faces[in_main], body_mod.rig().faces[~in_main]


def dress(b: body_mod.Body, garments: list, body_colors: np.ndarray, rng: np.random.Generator, voxel: float = VOXEL_M):
    """The clothed outer surface (:class:`Clothed`) of body ``b`` in ``garments`` (as
    :func:`parse_garments` gives them). ``body_colors`` (N, 3) 0..1 colour the skin; ``rng``
    draws the garments' texture."""
    from scipy.spatial import cKDTree

    lv = body_levels(b)
    main = main_component()
    extras = _extras(b, garments, lv)
    V, J = b.vertices, b.joints
    grow = max_thickness(garments)
    lo, hi = V[main].min(axis=0) - grow, V[main].max(axis=0) + grow
    for _, kind, data in extras:
        if kind == "capsules":
            lo = np.minimum(lo, (data[0] - data[1][:, None]).min(axis=0))
            hi = np.maximum(hi, (data[0] + data[1][:, None]).max(axis=0))
        elif kind in ("outline", "cap"):
            r = data[3] if kind == "outline" else data[1]
            lo, hi = np.minimum(lo, data[0].min(axis=0) - r), np.maximum(hi, data[0].max(axis=0) + r)
            if kind == "outline":
                lo[1] = min(lo[1], data[1])
    grid = gs.grid_around(lo, hi, voxel)
    h = grid.voxel_size
    main_faces, rest_faces = _mesh()
    body = gs.scanline_fill(V, main_faces, grid)
    if len(rest_faces):
        body |= gs.scanline_fill(V, rest_faces, grid)
    # The head's details finer than the grid (the mouth, nostrils) closed: the tongue inside.
    head = V[_parts_mask(b.parts, ["head"])]
    a = np.maximum(np.floor((head.min(axis=0) - grid.origin) / h).astype(int) - 3, 0)
    z = np.minimum(np.ceil((head.max(axis=0) - grid.origin) / h).astype(int) + 4, grid.shape)
    gs.close_and_fill(body, tuple(slice(int(i), int(j)) for i, j in zip(a, z)), 2)
    surf = gs.surface_voxels(body)
    surf_idx = tuple(surf.T)
    surf_p = gs.centres(grid, surf_idx)
    tree = cKDTree(V)
    part_of = b.parts[tree.query(surf_p)[1]]
    thick, label = cover(surf_p, part_of, J, lv, garments)
    field = body.astype(np.float32)
    lab = np.full(grid.shape, -1, np.int8)
    # The surface voxels' distance to the body's surface.
    scene = gs.distance_scene(V, body_mod.rig().faces)
    field[surf_idx] = gs.ramp((-gs.distance(scene, surf_p) - thick) / h)
    lab[surf_idx] = label
    # Around the body: each voxel's nearest body (surface) voxel gives its thickness and label.
    reach = grow / h + 3.0
    boxes = []
    for group in GROUPS:
        g = surf[np.isin(part_of, [body_mod.PARTS.index(n) for n in group])]
        if len(g):
            a, z = np.maximum(g.min(axis=0) - int(reach) - 2, 0), np.minimum(g.max(axis=0) + int(reach) + 3, grid.shape)
            boxes.append(tuple(slice(int(i), int(j)) for i, j in zip(a, z)))
    vox, src = gs.nearest_inside(body, boxes, reach)
    flat = np.ravel_multi_index(surf_idx, grid.shape)
    order = np.argsort(flat)
    k = order[np.searchsorted(flat[order], np.ravel_multi_index(src, grid.shape))]
    tv, lv_ = thick[k] / h, label[k]
    # The distance to the body: to the voxel centre nearest inside, less half a voxel (within half
    # a voxel of the truth); where the ramp is not saturated, to the surface itself.
    dist = np.sqrt(sum((np.asarray(a, np.float64) - b_) ** 2 for a, b_ in zip(vox, src))) - 0.5
    # A garment ends at its planes in space too (a cuff, a hem): each voxel in a band takes the
    # thinner of its nearest surface voxel's cover and the cover at its own place.
    band = np.flatnonzero((tv > 0) & (dist < tv + 1.5))
    t_own, l_own = cover(gs.centres(grid, tuple(c[band] for c in vox)), part_of[k[band]], J, lv, garments)
    thinner = t_own / h < tv[band]
    tv[band[thinner]], lv_[band[thinner]] = t_own[thinner] / h, l_own[thinner]
    edge = np.flatnonzero(np.abs(dist - tv) < 1.6)
    dist[edge] = gs.distance(scene, gs.centres(grid, tuple(c[edge] for c in vox))) / h
    val = gs.ramp(dist - tv)
    field[vox] = val
    claim = val >= 0.5
    lab[tuple(c[claim] for c in vox)] = lv_[claim]
    for li, kind, data in extras:
        _add_extra(field, lab, grid, li, kind, data, b, lv)
    verts, tri = gs.extract_surface(field, grid)
    garment = gs.vertex_labels(verts, grid, field >= 0.5, lab)
    vb = tree.query(verts)[1]
    miss = garment < 0
    garment[miss] = cover(verts[miss], b.parts[vb[miss]], J, lv, garments)[1]
    colors = body_colors[vb].copy()
    noise = rng.standard_normal((len(verts), 1))
    for li, g in enumerate(garments, start=1):
        sel = garment == li
        colors[sel] = np.clip(np.asarray(g["color"], float) / 255.0 * (1.0 + float(g["texture"]) * noise[sel]), 0, 1)
    return Clothed(verts, tri, colors, garment, ["skin"] + [g["kind"] for g in garments], b.parts[vb])


def _add_extra(field, lab, grid, li: int, kind: str, data, b: body_mod.Body, lv: dict) -> None:
    """Merge one solid of :func:`_extras` into the field and the labels."""
    if kind == "capsules":
        gs.merge(field, lab, *gs.capsules(grid, *data), li)
        return
    if kind == "cap":
        points, cap, ears, hf = data
        box, P = gs.box_points(grid, points.min(axis=0) - cap, points.max(axis=0) + cap)
        val = hair_region(P.reshape(-1, 3), lv, hf, ears, grid.voxel_size).reshape(P.shape[:3])
        need = (val > 0) & (field[box] < 1)
        val[need] = np.minimum(val[need], gs.convex_field(grid, points, cap, P[need]))
        val[~need] = 0
        gs.merge(field, lab, box, val, li)
        return
    if kind == "hulls":
        y0, y1, t, pnames = data
        faces = _mesh()[0]
        keep = _parts_mask(b.parts, pnames)[faces].all(axis=1)
        f = faces[keep]
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    else:  # outline: one shape for every slice
        points, y0, y1, t = data
        shape = gs.polygon_field(grid, points[:, [0, 2]], t)
    vr = gs.vertical_ramp(grid, y0, y1)
    for j in np.flatnonzero(vr > 0):
        if kind == "hulls":
            shape = gs.polygon_field(grid, gs.section_points(b.vertices, edges, grid.centers(1)[j]), t)
        if shape is not None:
            (sx, sz), val = shape
            gs.merge(field, lab, (sx, slice(int(j), int(j) + 1), sz), np.minimum(val, vr[j])[:, None, :], li)

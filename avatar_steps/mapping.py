"""The paper's 2D body-part mapping, unprojection and merging of views (section 3.2).

For a view and a body part with rows v_min..v_max in the reference's image and
v'_min..v'_max in the subject's, and on a row the columns u_min(v)..u_max(v)
and u'_min(v')..u'_max(v'), the paper maps a reference point (u, v) to

    s_v = (v'_max - v'_min + 1) / (v_max - v_min + 1),     v' = s_v (v - v_min) + v'_min
    s_u = (u'_max(v') - u'_min(v') + 1) / (u_max(v) - u_min(v) + 1),
                                                            u' = s_u (u - u_min(v)) + u'_min(v')

The "+ 1" counts whole pixels: here the limits are the pixels' outer edges
(centre -/+ 0.5, CONVENTIONS.md's pixel centres), so the edges of a part map
exactly onto the edges of the same part. The mapped point is unprojected at
the depth of the vertex it came from (the paper's assumption that the viewer
is far), and each vertex becomes the mean of its positions over the views that
see it; vertices no view sees follow their neighbours (harmonic interpolation
of the displacement over the mesh).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PartExtent:
    """Pixel limits of one part in one image: rows v0..v1 and, per row, u0[v]..u1[v].

    Rows inside v0..v1 where the part has no pixel take limits interpolated
    from the rows around them.
    """

    v0: int
    v1: int
    u0: np.ndarray  # (v1 - v0 + 1,) float
    u1: np.ndarray


def part_extent(mask: np.ndarray) -> PartExtent | None:
    """The extent of a part given as an (H, W) bool mask; None when empty."""
    rows = np.nonzero(mask.any(axis=1))[0]
    if len(rows) == 0:
        return None
    v0, v1 = int(rows[0]), int(rows[-1])
    sub = mask[v0:v1 + 1]
    has = sub.any(axis=1)
    w = sub.shape[1]
    u0 = np.where(has, np.argmax(sub, axis=1), np.nan).astype(float)
    u1 = np.where(has, w - 1 - np.argmax(sub[:, ::-1], axis=1), np.nan).astype(float)
    if not has.all():
        r = np.arange(len(has))
        u0 = np.interp(r, r[has], u0[has])
        u1 = np.interp(r, r[has], u1[has])
    return PartExtent(v0, v1, u0, u1)


def map_points(uv: np.ndarray, ref: PartExtent, sub: PartExtent) -> np.ndarray:
    """Map reference pixels (N, 2) of one part onto the subject's part (the paper's s_v, s_u)."""
    u, v = uv[:, 0], uv[:, 1]
    sv = (sub.v1 - sub.v0 + 1) / (ref.v1 - ref.v0 + 1)
    vp = sv * (v - (ref.v0 - 0.5)) + (sub.v0 - 0.5)
    r = np.clip(np.floor(v + 0.5).astype(int) - ref.v0, 0, ref.v1 - ref.v0)
    rp = np.clip(np.floor(vp + 0.5).astype(int) - sub.v0, 0, sub.v1 - sub.v0)
    su = (sub.u1[rp] - sub.u0[rp] + 1) / (ref.u1[r] - ref.u0[r] + 1)
    up = su * (u - (ref.u0[r] - 0.5)) + (sub.u0[rp] - 0.5)
    return np.stack([up, vp], axis=1)


def unproject(cam, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """World points (N, 3) at pixels (N, 2) and camera depths z (N,) (no distortion)."""
    x = np.c_[uv, np.ones(len(uv))] @ np.linalg.inv(cam.K).T * depth[:, None]
    return (x - cam.t) @ cam.R


def visible_vertices(cam, vertices: np.ndarray, depth_map: np.ndarray, tol: float = 0.015):
    """Vertices the view sees: in frame and within ``tol`` metres of the rendered depth.

    Returns (indices, uv (N, 2), z (N,)).
    """
    uv, z = cam.project(vertices)
    p = np.floor(uv + 0.5).astype(int)
    ok = (p[:, 0] >= 0) & (p[:, 1] >= 0) & (p[:, 0] < cam.width) & (p[:, 1] < cam.height) & (z > 0)
    idx = np.nonzero(ok)[0]
    d = depth_map[p[idx, 1], p[idx, 0]]
    seen = np.abs(d - z[idx]) < tol
    idx = idx[seen]
    return idx, uv[idx], z[idx]


def _adjacency(faces: np.ndarray, n: int):
    import scipy.sparse as sp

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    A = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    return ((A + A.T) > 0).astype(float)


def smooth_field(faces: np.ndarray, values: np.ndarray, iterations: int, weight: float = 0.5) -> np.ndarray:
    """Laplacian smoothing of a per-vertex field (n, k): each step moves a value halfway to its
    neighbours' mean. Keeps thin, crowded parts (fingers, toes) from folding into each other
    when neighbouring vertices were mapped from different views."""
    if iterations <= 0:
        return values
    import scipy.sparse as sp

    A = _adjacency(faces, len(values))
    deg = np.asarray(A.sum(1)).ravel()
    M = sp.diags(1.0 / np.maximum(deg, 1)) @ A
    out = values.copy()
    for _ in range(iterations):
        out = (1 - weight) * out + weight * (M @ out)
    return out


def harmonic_fill(faces: np.ndarray, n: int, known: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Values (n, k) on a mesh: given where ``known``, harmonic (graph Laplacian) elsewhere."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    out = values.copy()
    unknown = ~known
    if not unknown.any() or not known.any():
        return out
    A = _adjacency(faces, n)
    L = sp.diags(np.asarray(A.sum(1)).ravel()) - A
    ui = np.nonzero(unknown)[0]
    ki = np.nonzero(known)[0]
    Luu = L[ui][:, ui].tocsc()
    Luk = L[ui][:, ki]
    # Isolated unknown pieces (no path to a known vertex) keep a zero displacement.
    reg = sp.identity(len(ui), format="csc") * 1e-9
    rhs = -Luk @ values[ki]
    out[ui] = np.column_stack([spsolve(Luu + reg, rhs[:, k]) for k in range(values.shape[1])])
    return out


@dataclass
class Reshaped:
    vertices: np.ndarray
    seen: np.ndarray        # (N,) views that saw each vertex
    per_view: list          # per view: (vertex indices, mapped world points)


def reshape_paper(vertices, faces, cameras, ref_parts_maps, ref_depths, subject_maps, n_parts: int,
                  smooth_iterations: int = 10, rigid_parts=(), parts=None) -> Reshaped:
    """The paper's method: map, unproject at the same depth, average over views.

    Parameters
    ----------
    vertices, faces : the aligned reference (world, metres).
    cameras : the views.
    ref_parts_maps, ref_depths : per view, the reference's part id (-1 off) and depth maps.
    subject_maps : per view, the subject's part id map (-1 off).
    smooth_iterations : Laplacian smoothing steps of the displacement after the merge (0 = the
        paper's plain mean).
    rigid_parts, parts : part ids that move as a whole (their vertices' mean displacement), and
        the part of each vertex: hands and feet, whose fingers and toes the silhouettes cannot
        resolve, keep their shape instead of folding.
    """
    n = len(vertices)
    acc = np.zeros((n, 3))
    cnt = np.zeros(n, int)
    per_view = []
    for cam, rp, rd, sm in zip(cameras, ref_parts_maps, ref_depths, subject_maps):
        idx, uv, z = visible_vertices(cam, vertices, rd)
        p = np.floor(uv + 0.5).astype(int)
        part = rp[p[:, 1], p[:, 0]]  # the part a vertex belongs to in this view (the paper)
        moved_i, moved_x = [], []
        for k in range(n_parts):
            sel = part == k
            if not sel.any():
                continue
            ref_e = part_extent(rp == k)
            sub_e = part_extent(sm == k)
            if ref_e is None or sub_e is None:
                continue
            uvp = map_points(uv[sel], ref_e, sub_e)
            moved_i.append(idx[sel])
            moved_x.append(unproject(cam, uvp, z[sel]))
        if moved_i:
            mi, mx = np.concatenate(moved_i), np.concatenate(moved_x)
            np.add.at(acc, mi, mx)
            np.add.at(cnt, mi, 1)
            per_view.append((mi, mx))
        else:
            per_view.append((np.zeros(0, int), np.zeros((0, 3))))
    seen = cnt > 0
    disp = np.zeros((n, 3))
    disp[seen] = acc[seen] / cnt[seen, None] - vertices[seen]
    disp = harmonic_fill(faces, n, seen, disp)
    for k in rigid_parts:
        sel = parts == k
        if sel.any():
            disp[sel] = disp[sel].mean(axis=0)
    disp = smooth_field(faces, disp, smooth_iterations)
    return Reshaped(vertices + disp, cnt, per_view)

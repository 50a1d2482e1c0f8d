"""The paper's 2D body-part mapping, unprojection and merging of views (section 3.2).

For a view and a body part with rows v_min..v_max in the reference's image and
v'_min..v'_max in the subject's, and on a row the columns u_min(v)..u_max(v)
and u'_min(v')..u'_max(v'), the paper maps a reference point (u, v) to

    s_v = (v'_max - v'_min + 1) / (v_max - v_min + 1),     v' = s_v (v - v_min) + v'_min
    s_u = (u'_max(v') - u'_min(v') + 1) / (u_max(v) - u_min(v) + 1),
                                                            u' = s_u (u - u_min(v)) + u'_min(v')

The "+ 1" counts whole pixels: here the limits are the pixels' outer edges
(centre -/+ 0.5, docs/conventions.md's pixel centres), so the edges of a part map
exactly onto the edges of the same part. The mapped point is unprojected at
the depth of the vertex it came from (the paper's assumption that the viewer
is far), and each vertex becomes the mean of its positions over the views that
see it; vertices no view sees follow their neighbours (harmonic interpolation
of the displacement over the mesh).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps.render import MeshRenderer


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
    sub = mask[v0 : v1 + 1]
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
    from scipy.sparse.linalg import splu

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
    # One factorisation for all k columns (a colour's three channels, a displacement's three axes).
    sol = splu((Luu + reg).tocsc()).solve(np.asarray(rhs, np.float64).reshape(len(ui), -1))
    out[ui] = sol.reshape(out[ui].shape)
    return out


@dataclass
class Reshaped:
    vertices: np.ndarray
    seen: np.ndarray  # (N,) views that saw each vertex
    per_view: list  # per view: (vertex indices, mapped world points)


def reshape_paper(
    vertices,
    faces,
    cameras,
    ref_parts_maps,
    ref_depths,
    subject_maps,
    n_parts: int,
    smooth_iterations: int = 10,
    rigid_parts=(),
    parts=None,
    merge: str = "mean",
) -> Reshaped:
    """The paper's method: map, unproject at the same depth, average over views.

    Parameters
    ----------
    vertices, faces : the aligned reference (world, metres).
    cameras : the views.
    ref_parts_maps, ref_depths : per view, the reference's part id (-1 off) and depth maps.
    subject_maps : per view, the subject's part id map (-1 off).
    smooth_iterations : Laplacian smoothing steps of the displacement after the merge (0 = the
        paper's plain mean).
    merge : ``mean`` (the paper: each vertex at the mean of its mapped positions) or ``lsq``:
        the 3D displacement that best explains every view's in-plane move (least squares on the
        planes normal to the lines of sight), which a mean dilutes when one view moves a
        vertex and another, seeing it edge-on, cannot.
    rigid_parts, parts : part ids that move as a whole (their vertices' mean displacement), and
        the part of each vertex: hands and feet, whose fingers and toes the silhouettes cannot
        resolve, keep their shape instead of folding.
    """
    n = len(vertices)
    acc = np.zeros((n, 3))
    cnt = np.zeros(n, int)
    normal_eq = np.zeros((n, 3, 3))
    rhs = np.zeros((n, 3))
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
            # A vertex is moved once per view (one part each), so plain indexed adds suffice.
            acc[mi] += mx
            cnt[mi] += 1
            if merge == "lsq":
                ray = vertices[mi] - cam.center
                ray /= np.linalg.norm(ray, axis=1, keepdims=True)
                Pk = np.eye(3)[None] - ray[:, :, None] * ray[:, None, :]
                normal_eq[mi] += Pk
                rhs[mi] += np.einsum("nij,nj->ni", Pk, mx - vertices[mi])
            per_view.append((mi, mx))
        else:
            per_view.append((np.zeros(0, int), np.zeros((0, 3))))
    seen = cnt > 0
    disp = np.zeros((n, 3))
    if merge == "lsq":
        # A small ridge keeps the direction no view constrains (along a lone view's sight) still.
        A = normal_eq[seen] + 1e-3 * np.eye(3)[None]
        disp[seen] = np.linalg.solve(A, rhs[seen][..., None])[..., 0]
    elif merge == "mean":
        disp[seen] = acc[seen] / cnt[seen, None] - vertices[seen]
    else:
        raise ValueError(f"unknown merge {merge!r} (mean or lsq)")
    disp = harmonic_fill(faces, n, seen, disp)
    for k in rigid_parts:
        sel = parts == k
        if sel.any():
            disp[sel] = disp[sel].mean(axis=0)
    disp = smooth_field(faces, disp, smooth_iterations)
    return Reshaped(vertices + disp, cnt, per_view)


def outline_samples(mask: np.ndarray, field, stride: int):
    """Outline pixels of a silhouette (u, v) and their outward unit normals.

    ``field``: the mask's (signed distance, gx, gy) from :func:`avatar_steps.mapping.silhouette_fields`.
    """
    import cv2

    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2)), np.zeros((0, 2))
    pts = np.concatenate([c[::stride, 0, :] for c in contours]).astype(np.float64)
    _, gx, gy = field
    p = pts.astype(np.int64)
    n = np.stack([gx[p[:, 1], p[:, 0]], gy[p[:, 1], p[:, 0]]], axis=1).astype(np.float64)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    ok = norm[:, 0] > 1e-6
    return pts[ok], n[ok] / norm[ok]


def signed_distance(mask: np.ndarray) -> np.ndarray:
    """Signed distance (pixels) to a silhouette's outline at its pixels' edges: > 0 outside."""
    import cv2

    m = mask.astype(np.uint8)
    d_out = cv2.distanceTransform(1 - m, cv2.DIST_L2, 5)  # outside pixels: to the nearest inside centre
    d_in = cv2.distanceTransform(m, cv2.DIST_L2, 5)  # inside pixels: to the nearest outside centre
    return np.where(mask, -(d_in - 0.5), d_out - 0.5).astype(np.float32)


def sample_image(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """An image's (H, W) or (H, W, C) values at pixel positions uv (n, 2): (n,) or (n, C),
    bilinear, the border replicated outside."""
    import cv2

    return cv2.remap(
        img,
        uv[:, 0].astype(np.float32).reshape(-1, 1),
        uv[:, 1].astype(np.float32).reshape(-1, 1),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    ).reshape(len(uv), *img.shape[2:])


def silhouette_fields(masks) -> list:
    """Per mask: its signed distance (pixels, > 0 outside) and the distance's gradient (gx, gy)."""
    out = []
    for m in masks:
        s = signed_distance(m)
        gy, gx = np.gradient(s)
        out.append((s, gx.astype(np.float32), gy.astype(np.float32)))
    return out


def outline_moves(V, faces, cameras, fields, band_px: float = 2.0, max_step_px: float = 3.0, deadband_px: float = 0.0):
    """Moves of the rendered outline's vertices onto each view's silhouette, as normal equations.

    In each view the vertices on the mesh's rendered outline (within ``band_px``) and not hidden
    move in the image plane, at their own depth, along the silhouette's distance gradient by the
    signed distance to its outline (clipped to ``max_step_px``, less ``deadband_px``: within it, stay).
    Returns (A (n, 3, 3), b (n, 3)): summed projectors normal to the lines of sight and their
    projected moves, so that the least-squares move of vertex i solves ``A[i] d = b[i]``.
    """
    n = len(V)
    normal_eq = np.zeros((n, 3, 3))
    rhs = np.zeros((n, 3))
    r = MeshRenderer(V, faces)
    for cam, (sdf, gx, gy) in zip(cameras, fields):
        g = r.render(cam, shade=False, need=("depth",))
        own = signed_distance(g.mask)
        uv, z = cam.project(V)
        ok = (uv[:, 0] >= 0) & (uv[:, 1] >= 0) & (uv[:, 0] <= cam.width - 1) & (uv[:, 1] <= cam.height - 1)
        idx = np.nonzero(ok)[0]
        o = sample_image(own, uv[idx])
        near = np.abs(o) < band_px
        idx, o = idx[near], o[near]
        if len(idx) == 0:
            continue
        # Only the front of the outline: the vertex must not be hidden behind the mesh.
        p = np.clip(np.floor(uv[idx] + 0.5).astype(int), 0, [cam.width - 1, cam.height - 1])
        d = g.depth[p[:, 1], p[:, 0]]
        front = ~(z[idx] > d + 0.02)
        idx, o = idx[front], o[front]
        q = uv[idx]
        # The mesh's own outline distance is subtracted: a vertex just inside its own outline
        # is not asked to reach the silhouette's outline, only the outline itself is.
        s = sample_image(sdf, q) - o
        gvec = np.stack([sample_image(gx, q), sample_image(gy, q)], axis=1)
        gn = np.linalg.norm(gvec, axis=1, keepdims=True)
        good = gn[:, 0] > 1e-3
        idx, q, s, gvec, gn = idx[good], q[good], s[good], gvec[good], gn[good]
        # Within the dead band the vertex is asked to stay (a zero move), not left free.
        s = np.sign(s) * np.maximum(np.abs(s) - deadband_px, 0.0)
        step = -np.clip(s, -max_step_px, max_step_px)[:, None] * gvec / gn
        target = unproject(cam, q + step, z[idx])
        ray = V[idx] - cam.center
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        Pk = np.eye(3)[None] - ray[:, :, None] * ray[:, None, :]
        normal_eq[idx] += Pk  # idx: distinct vertices (a selection of np.nonzero's)
        rhs[idx] += np.einsum("nij,nj->ni", Pk, target - V[idx])
    r.release()
    return normal_eq, rhs


def refine_silhouettes(
    vertices,
    faces,
    cameras,
    masks,
    iterations: int = 4,
    band_px: float = 2.0,
    max_step_px: float = 3.0,
    smooth_iterations: int = 4,
    rigid_parts=(),
    parts=None,
):
    """Snap the avatar's outline onto the silhouettes, view by view (beyond the paper).

    In each view, the vertices on the rendered avatar's outline (within ``band_px`` of it)
    move in the image plane, at their own depth, along the silhouette's distance gradient
    by the signed distance to the silhouette's outline (at most ``max_step_px``); the
    moves of all views are merged by least squares on the planes normal to the lines of
    sight, smoothed over the mesh, and applied; repeated ``iterations`` times.
    """
    V = np.asarray(vertices, float).copy()
    n = len(V)
    fields = silhouette_fields(masks)
    for _ in range(iterations):
        normal_eq, rhs = outline_moves(V, faces, cameras, fields, band_px, max_step_px)
        moved = np.trace(normal_eq, axis1=1, axis2=2) > 0
        disp = np.zeros((n, 3))
        disp[moved] = np.linalg.solve(normal_eq[moved] + 1e-3 * np.eye(3)[None], rhs[moved][..., None])[..., 0]
        for k in rigid_parts:
            sel = parts == k
            if sel.any():
                disp[sel] = disp[sel].mean(axis=0)
        # Spread the outline's moves to the vertices around them (the others weigh nothing).
        w = moved.astype(float)[:, None]
        num = smooth_field(faces, disp * w, smooth_iterations)
        den = smooth_field(faces, w, smooth_iterations)
        V += np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0) * np.minimum(1.0, den * 4)
    return V

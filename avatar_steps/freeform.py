"""The fit method's free-form layer: the fitted body's surface moved onto the silhouettes.

After the body model explains the silhouettes (:mod:`avatar_steps.fit`), a Laplacian-
regularised displacement of its vertices explains what the model cannot (hair, clothes, a
shape outside its space), kept inside the visual hull by a distance field of the hull.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.mapping import outline_moves, silhouette_fields


def mesh_laplacian(faces: np.ndarray, n: int):
    """The mesh's uniform (graph) Laplacian ``I - D^-1 A`` as a sparse (n, n) matrix."""
    import scipy.sparse as sp

    i = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2], faces[:, 1], faces[:, 2], faces[:, 0]])
    j = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0], faces[:, 0], faces[:, 1], faces[:, 2]])
    A = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    A.data[:] = 1.0  # duplicates (edges of two triangles) count once
    deg = np.asarray(A.sum(axis=1)).ravel()
    return sp.identity(n, format="csr") - sp.diags(1.0 / np.maximum(deg, 1)) @ A


_SMOOTHNESS: dict = {}


def _smoothness(faces: np.ndarray, n: int):
    """``L^T L`` of the mesh's Laplacian, permuted by a fill-reducing order of its pattern, and
    that order (SuperLU's minimum degree on ``A^T + A``), per mesh (the reference's faces are
    the same in every fit of a process)."""
    import hashlib

    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    key = (n, hashlib.sha1(faces.tobytes()).hexdigest())
    if key not in _SMOOTHNESS:
        L = mesh_laplacian(faces, n)
        LtL = (L.T @ L).tocsc()
        K = (sp.identity(n, format="csc") + LtL).tocsc()
        order = splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}).perm_c
        perm = np.argsort(order)
        if len(_SMOOTHNESS) >= 4:
            _SMOOTHNESS.pop(next(iter(_SMOOTHNESS)))
        _SMOOTHNESS[key] = (LtL[perm][:, perm].tocsc(), perm)
    return _SMOOTHNESS[key]


def hull_distance(occupancy: np.ndarray, origin, voxel_size: float, max_cells: int = 160):
    """Distance (metres) outside a hull, per voxel, and its gradient: for keeping points inside.

    Hulls finer than ``max_cells`` along a side are first pooled (a coarse voxel is inside when
    any of its voxels is), which only widens the hull, so that a 512^3 hull costs what a
    128^3 one does in time and memory.
    """
    from scipy.ndimage import distance_transform_edt

    occ = np.asarray(occupancy, bool)
    f = int(np.ceil(max(occ.shape) / max_cells))
    if f > 1:
        pad = [(0, (-n) % f) for n in occ.shape]
        o = np.pad(occ, pad)
        occ = o.reshape(o.shape[0] // f, f, o.shape[1] // f, f, o.shape[2] // f, f).any(axis=(1, 3, 5))
        voxel_size = voxel_size * f
    d = (distance_transform_edt(~occ) * voxel_size).astype(np.float32)
    return d, np.stack(np.gradient(d, voxel_size), axis=-1), np.asarray(origin, float), float(voxel_size)


def trilinear(field: np.ndarray, X: np.ndarray, origin, voxel_size) -> np.ndarray:
    """A voxel field (nx, ny, nz[, C]) interpolated trilinearly at the world points X (n, 3).

    ``origin``: the outer corner of voxel (0, 0, 0); ``voxel_size``: the cell side. Returns
    (n,) or (n, C); points outside the grid take the nearest border value."""
    from scipy.ndimage import map_coordinates

    c = ((X - origin) / voxel_size - 0.5).T  # voxel centres at integer coordinates
    if field.ndim == 3:
        return map_coordinates(field, c, order=1, mode="nearest")
    return np.stack([map_coordinates(field[..., k], c, order=1, mode="nearest") for k in range(field.shape[-1])], 1)


def refine_surface(
    vertices,
    faces,
    cameras,
    masks,
    hull=None,
    iterations: int = 3,
    laplacian: float = 30.0,
    deadband_px: float = 0.0,
    band_px: float = 1.5,
    max_step_px: float = 2.0,
    fields=None,
) -> np.ndarray:
    """Free-form refinement of the fitted surface: vertex offsets onto the silhouettes.

    Each iteration moves the rendered outline's vertices onto the silhouettes where they
    disagree by more than ``deadband_px`` (:func:`avatar_steps.mapping.outline_moves`), then
    solves for offsets D of all vertices minimising ``sum_i w_i |D_i - d_i|^2 + laplacian *
    |L D|^2`` (L the mesh Laplacian, so the offsets are smooth and the fitted detail is kept),
    and pulls any vertex more than one voxel outside the visual hull back onto it.

    ``hull``: (occupancy, origin, voxel_size) or None; ``fields``: the masks'
    :func:`avatar_steps.mapping.silhouette_fields`, when the caller has them.
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    V = np.asarray(vertices, float).copy()
    n = len(V)
    LtL, perm = _smoothness(np.ascontiguousarray(faces, np.int64), n)
    fields = silhouette_fields(masks) if fields is None else fields
    hd = hull_distance(*hull) if hull is not None else None
    for _ in range(iterations):
        A3, b3 = outline_moves(V, faces, cameras, fields, band_px, max_step_px, deadband_px)
        moved = np.trace(A3, axis1=1, axis2=2) > 0
        if not moved.any():
            break
        d = np.zeros((n, 3))
        d[moved] = np.linalg.solve(A3[moved] + 1e-3 * np.eye(3)[None], b3[moved][..., None])[..., 0]
        # A small pull to zero keeps shells the outline never reaches (eyes, teeth) in place.
        # Symmetric positive definite: a symmetric ordering and no pivoting, 2 to 3 times faster
        # than SuperLU's default (same solution to 1e-13).
        # The ordering is the mesh's (the pattern of K never changes), found once: the system is
        # solved permuted, with SuperLU's natural order.
        K = (sp.diags((moved.astype(float) + 1e-4)[perm]) + laplacian * LtL).tocsc()
        lu = splu(K, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        V[perm] += lu.solve((d * moved[:, None])[perm])
        if hd is not None:
            dist, grad, origin, vs = hd
            out = trilinear(dist, V, origin, vs)
            # Beyond the hull's box nothing is known (a view may cut the subject at its frame
            # there: a hand out of the picture); the field's border value would pull it back.
            rel = (V - origin) / vs
            far = (out > vs) & np.all((rel >= 0) & (rel <= np.array(dist.shape)), axis=1)
            if far.any():
                g = trilinear(grad, V[far], origin, vs)
                g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-9)
                V[far] -= (out[far] - vs)[:, None] * g
    return V

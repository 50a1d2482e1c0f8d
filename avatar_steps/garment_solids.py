"""The voxel operations behind the garments (:mod:`avatar_steps.garments`).

Everything is a soft occupancy on a grid of cubic voxels (:class:`hull.Grid`, value 1 inside,
0 outside, a ramp one voxel wide across each surface, so that marching cubes places the
surface between voxel centres): the body voxelised by a scanline fill, the space around it
measured by a Euclidean distance transform (in overlapping boxes, each around a group of body
parts), per-slice convex hulls (skirts, a coat's hem), chains of capsules (a bun, a ponytail)
and extruded outlines (long hair). The union is the maximum; its outer surface comes from
marching cubes: closed, since every solid keeps a margin of empty voxels from the box's sides.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.hull import Grid


def grid_around(lo, hi, voxel: float, margin: int = 3) -> Grid:
    """A grid of ``voxel`` metres covering the box [lo, hi] with ``margin`` empty voxels each side."""
    lo = np.asarray(lo, float) - margin * voxel
    hi = np.asarray(hi, float) + margin * voxel
    return Grid(lo, float(voxel), tuple(int(n) for n in np.ceil((hi - lo) / voxel)))


def centres(grid: Grid, idx) -> np.ndarray:
    """World coordinates (n, 3) of the voxel centres at ``idx`` (a tuple of three index arrays)."""
    return grid.origin + (np.stack(idx, axis=1) + 0.5) * grid.voxel_size


def scanline_fill(vertices: np.ndarray, faces: np.ndarray, grid: Grid) -> np.ndarray:
    """Occupancy (bool [nx, ny, nz]) of a closed mesh at the voxel centres, one ray per (x, y)
    column along +Z: a centre is inside after an odd number of hits. Columns with an odd hit
    count (a ray grazing an edge) are sampled by Open3D's occupancy instead."""
    import open3d as o3d

    nx, ny, nz = grid.shape
    h = grid.voxel_size
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32))
    )
    X, Y = np.meshgrid(grid.centers(0), grid.centers(1), indexing="ij")
    used = np.asarray(vertices)[np.unique(faces)]
    cols = np.flatnonzero(  # the columns that may meet the mesh
        ((X >= used[:, 0].min()) & (X <= used[:, 0].max()) & (Y >= used[:, 1].min()) & (Y <= used[:, 1].max())).ravel()
    )
    z0 = float(grid.origin[2]) - 1.0
    rays = np.zeros((len(cols), 6), np.float32)
    rays[:, 0], rays[:, 1], rays[:, 2], rays[:, 5] = X.ravel()[cols], Y.ravel()[cols], z0, 1.0
    hits = scene.list_intersections(o3d.core.Tensor(rays))
    counts = np.diff(hits["ray_splits"].numpy().astype(np.int64))
    t = hits["t_hit"].numpy().astype(np.float64)
    ray = np.repeat(cols, counts)
    k = np.clip(np.ceil((z0 + t - grid.origin[2]) / h - 0.5).astype(np.int64), 0, nz)  # first centre past the hit
    toggles = np.zeros((nx * ny, nz + 1), np.int8)
    np.add.at(toggles, (ray, k), 1)
    occ = (np.cumsum(toggles[:, :nz], axis=1, dtype=np.int16) & 1).astype(bool)
    odd = np.flatnonzero(counts % 2 == 1)
    if len(odd):
        zs = grid.centers(2)
        P = np.concatenate([np.column_stack([np.repeat(rays[r : r + 1, :2], nz, 0), zs]) for r in odd])
        odd = cols[odd]
        occ[odd] = (scene.compute_occupancy(o3d.core.Tensor(P.astype(np.float32)), nsamples=3).numpy() > 0.5).reshape(
            len(odd), nz
        )
    return occ.reshape(nx, ny, nz)


def surface_voxels(solid: np.ndarray) -> np.ndarray:
    """(n, 3) int indices of the solid's voxels with a neighbour (of 26) outside it."""
    from scipy import ndimage

    inner = ndimage.binary_erosion(solid, structure=np.ones((3, 3, 3), bool), border_value=0)
    return np.argwhere(solid & ~inner)


def close_and_fill(solid: np.ndarray, box: tuple, radius: int) -> None:
    """Close the solid within ``box`` (three slices) by a ball of ``radius`` voxels and fill the
    cavities left inside (in place): a mouth open by a slit becomes solid."""
    from scipy import ndimage

    r = np.arange(-radius, radius + 1)
    ball = (r[:, None, None] ** 2 + r[None, :, None] ** 2 + r[None, None, :] ** 2) <= radius**2
    sub = np.pad(solid[box], radius + 1)
    closed = ndimage.binary_closing(sub, structure=ball)
    filled = ndimage.binary_fill_holes(closed)[(slice(radius + 1, -radius - 1),) * 3]
    solid[box] |= filled


def nearest_inside(solid: np.ndarray, boxes: list, reach: float, workers: int = 2):
    """Each voxel outside ``solid`` within ``reach`` voxels of it: its nearest solid voxel.

    The Euclidean feature transform runs in each box of ``boxes`` (tuples of three slices; on
    ``workers`` threads) and the nearest over the boxes is kept, the first box's on a tie: exact
    for every voxel whose nearest solid voxel lies in a box holding both (boxes around groups
    of the solid, grown by ``reach``). Returns (voxels, sources): two tuples of three index arrays."""
    from concurrent.futures import ThreadPoolExecutor

    r2 = int(np.floor(reach**2))

    def one(box):
        from scipy import ndimage

        sub = solid[box]
        if not sub.any():
            return None
        ft = ndimage.distance_transform_edt(~sub, return_distances=False, return_indices=True)
        d2 = np.zeros(sub.shape, np.int32)
        for a in range(3):
            shape = [1, 1, 1]
            shape[a] = sub.shape[a]
            d2 += (ft[a] - np.arange(sub.shape[a], dtype=np.int32).reshape(shape)) ** 2
        near = np.nonzero((d2 <= r2) & ~sub)
        off = [s.start for s in box]
        at = np.ravel_multi_index(tuple(i + o for i, o in zip(near, off)), solid.shape)
        src = np.ravel_multi_index(tuple(ft[a][near] + off[a] for a in range(3)), solid.shape)
        return at, d2[near], src

    best = np.full(solid.size, np.iinfo(np.int32).max, np.int32)
    src = np.zeros(solid.size, np.int64)
    with ThreadPoolExecutor(workers) as pool:
        for res in pool.map(one, boxes):
            if res is not None:
                at, d2, s = res
                upd = d2 < best[at]
                best[at[upd]], src[at[upd]] = d2[upd], s[upd]
    vox = np.flatnonzero(best <= r2)
    return np.unravel_index(vox, solid.shape), np.unravel_index(src[vox], solid.shape)


def distance_scene(vertices: np.ndarray, faces: np.ndarray):
    """An Open3D scene of a mesh, for :func:`distance`."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32))
    )
    return scene


def distance(scene, points: np.ndarray) -> np.ndarray:
    """(n,) float64: each point's distance (metres) to the scene's nearest triangle."""
    import open3d as o3d

    return scene.compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy().astype(np.float64)


def ramp(d_over_h) -> np.ndarray:
    """Soft occupancy from a signed distance in voxels (negative inside): 1 inside, 0 outside,
    0.5 on the surface, linear over two voxels across it (so that each voxel edge the surface
    crosses has both ends on the slope, and marching cubes places it where it is)."""
    return np.clip(0.5 - 0.5 * np.asarray(d_over_h, np.float32), 0.0, 1.0)


def section_points(vertices: np.ndarray, edges: np.ndarray, y: float) -> np.ndarray:
    """(m, 2) the (x, z) points where the mesh ``edges`` (E, 2) cross the height ``y``."""
    ya, yb = vertices[edges[:, 0], 1], vertices[edges[:, 1], 1]
    cross = (np.minimum(ya, yb) <= y) & (np.maximum(ya, yb) > y)
    a, b = vertices[edges[cross, 0]], vertices[edges[cross, 1]]
    s = (y - a[:, 1]) / (b[:, 1] - a[:, 1])
    p = a + s[:, None] * (b - a)
    return p[:, [0, 2]]


def polygon_field(grid: Grid, points: np.ndarray, grow_m: float):
    """The soft occupancy in one X-Z slice of the 2D convex hull of ``points`` (m, 2) (x, z)
    metres, grown by ``grow_m``: (box, values) with box two slices (x, z) of the voxels it may
    touch, or None for fewer than three points. The distance is the largest over the hull's
    edge lines (exact inside and beside each edge, mitred at the corners)."""
    import cv2

    if len(points) < 3:
        return None
    hull = cv2.convexHull(np.asarray(points, np.float32)).reshape(-1, 2).astype(np.float64)
    if len(hull) < 3:
        return None
    h = grid.voxel_size
    o = grid.origin[[0, 2]]
    lo = np.maximum(0, np.floor((hull.min(axis=0) - grow_m - 2 * h - o) / h).astype(int))
    hi = np.minimum(np.array(grid.shape)[[0, 2]], np.ceil((hull.max(axis=0) + grow_m + 2 * h - o) / h).astype(int) + 1)
    xs = o[0] + (np.arange(lo[0], hi[0]) + 0.5) * h
    zs = o[1] + (np.arange(lo[1], hi[1]) + 0.5) * h
    e = np.roll(hull, -1, axis=0) - hull
    n = np.column_stack([e[:, 1], -e[:, 0]]) / np.linalg.norm(e, axis=1, keepdims=True).clip(1e-12)
    if ((hull.mean(axis=0) - hull) * n).sum(axis=1).max() > 0:  # clockwise: turn the normals out
        n = -n
    c = (n * hull).sum(axis=1)
    d = (xs[:, None, None] * n[:, 0] + zs[None, :, None] * n[:, 1] - c).max(axis=2)
    return (slice(int(lo[0]), int(hi[0])), slice(int(lo[1]), int(hi[1]))), ramp((d - grow_m) / h)


def convex_field(grid: Grid, points: np.ndarray, grow_m: float, P: np.ndarray, cell_m: float = 0.01) -> np.ndarray:
    """The soft occupancy at the points ``P`` (..., 3) of the 3D convex hull of ``points`` (n, 3)
    metres grown by ``grow_m`` (the largest distance over its facets' planes; the hull of one
    point per ``cell_m`` cube, the farthest from the centre, so that it has few facets)."""
    from scipy.spatial import ConvexHull

    c = points.mean(axis=0)
    cell = np.floor((points - c) / cell_m).astype(np.int64)
    far = np.lexsort((-np.linalg.norm(points - c, axis=1), cell[:, 2], cell[:, 1], cell[:, 0]))
    first = np.ones(len(far), bool)
    first[1:] = (np.diff(cell[far], axis=0) != 0).any(axis=1)
    eq = ConvexHull(points[far[first]]).equations  # n . p + d <= 0 inside, n unit
    flat = P.reshape(-1, 3).astype(np.float32)
    n, c = eq[:, :3].T.astype(np.float32), eq[:, 3].astype(np.float32)
    d = np.empty(len(flat), np.float32)
    for i in range(0, len(flat), 4096):
        d[i : i + 4096] = (flat[i : i + 4096] @ n + c).max(axis=1)
    return ramp((d.reshape(P.shape[:-1]) - grow_m) / grid.voxel_size)


def box_points(grid: Grid, lo, hi):
    """The three slices of the voxels within [lo, hi] (two voxels more each side) and their centres."""
    h = grid.voxel_size
    a = np.maximum(0, np.floor((np.asarray(lo) - 2 * h - grid.origin) / h).astype(int))
    b = np.minimum(grid.shape, np.ceil((np.asarray(hi) + 2 * h - grid.origin) / h).astype(int) + 1)
    box = tuple(slice(int(i), int(max(i, j))) for i, j in zip(a, b))
    axes = [grid.origin[k] + (np.arange(box[k].start, box[k].stop) + 0.5) * h for k in range(3)]
    return box, np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def vertical_ramp(grid: Grid, y0: float, y1: float) -> np.ndarray:
    """(ny,) soft occupancy of the band of heights y0..y1."""
    y = grid.centers(1)
    return np.minimum(ramp((y0 - y) / grid.voxel_size), ramp((y - y1) / grid.voxel_size))


def capsules(grid: Grid, points: np.ndarray, radii: np.ndarray):
    """The soft occupancy of a chain of capsules through ``points`` (n, 3) metres, the radius
    going linearly from ``radii[i]`` to ``radii[i + 1]`` along each segment (n = 1: a ball).
    Returns (box, values): the three slices of the voxels it may touch and their values."""
    points = np.asarray(points, float).reshape(-1, 3)
    radii = np.asarray(radii, float).ravel()
    h = grid.voxel_size
    box, P = box_points(grid, points.min(axis=0) - radii.max(), points.max(axis=0) + radii.max())
    val = np.zeros(P.shape[:3], np.float32)
    segs = [(0, 0)] if len(points) == 1 else [(i, i + 1) for i in range(len(points) - 1)]
    for i, j in segs:
        a, d = points[i], points[j] - points[i]
        L2 = float(d @ d)
        s = np.zeros(P.shape[:3]) if L2 == 0 else np.clip(((P - a) @ d) / L2, 0, 1)
        dist = np.linalg.norm(P - (a + s[..., None] * d), axis=-1)
        val = np.maximum(val, ramp((dist - (radii[i] + s * (radii[j] - radii[i]))) / h))
    return box, val


def extract_surface(field: np.ndarray, grid: Grid, gap: float = 0.01):
    """The outer surface of a soft occupancy: marching cubes at 0.5, its largest connected piece
    (inner cavities and crumbs dropped). Values within ``gap`` of 0.5 are first pushed out to
    0.5 +- gap (in place, each keeping its side), so that no vertex lies within ``gap`` of an
    edge's length of a voxel centre: the vertices around a centre stay apart, and no two
    triangles touch where they share no vertex. Returns vertices (n, 3) world metres and faces
    (m, 3) int64, wound outward."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from skimage.measure import marching_cubes

    for i in range(0, field.shape[0], 32):  # in slabs: no full-size temporaries
        f = field[i : i + 32]
        near = np.abs(f - 0.5) < gap
        f[near] = np.where(f[near] >= 0.5, 0.5 + gap, 0.5 - gap)
    v, f, _, _ = marching_cubes(field, level=0.5, allow_degenerate=False)
    f = f.astype(np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    n, lab = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(v),) * 2))
    if n > 1:
        keep = lab == np.bincount(lab).argmax()
        new = np.cumsum(keep) - 1
        f = new[f[keep[f[:, 0]]]]
        v = v[keep]
    verts = grid.origin + (v.astype(np.float64) + 0.5) * grid.voxel_size
    return verts, f[:, ::-1].copy()


def merge(field, lab, box, values, li) -> None:
    """Add a solid's soft occupancy ``values`` over ``box``; it labels the voxels it holds unless
    an outer layer (a higher label) holds them already."""
    f = field[box]
    np.maximum(f, values, out=f)
    held = values >= 0.5
    sub = lab[box]
    sub[held] = np.maximum(sub[held], li)


def vertex_labels(verts: np.ndarray, grid, solid: np.ndarray, lab: np.ndarray) -> np.ndarray:
    """Each surface vertex's label: that of the nearest solid voxel among the 8 around it (-1 where none)."""
    q = (verts - grid.origin) / grid.voxel_size - 0.5
    base = np.floor(q).astype(np.int64)
    best = np.full(len(q), np.inf)
    out = np.full(len(q), -1, np.int64)
    hi = np.array(grid.shape) - 1
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                c = np.clip(base + [dx, dy, dz], 0, hi)
                ci = tuple(c.T)
                d = ((q - c) ** 2).sum(axis=1)
                ok = solid[ci] & (lab[ci] >= 0) & (d < best)
                best[ok] = d[ok]
                out[ok] = lab[ci][ok]
    return out

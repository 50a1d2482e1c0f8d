"""The visual hull by the paper's plane sweep (section 3.1, figures 4 and 5).

A carving plane sweeps the box along Y, one XZ plane of voxel centres after
another. Each silhouette is projected onto the plane through the plane's
homography (projective texturing) and a per-voxel count of the views that see
foreground is kept, as the paper's stencil buffer does; a voxel is in the hull
when the count equals the number of views. Two backends give the same voxels:
``cpu`` (OpenCV ``warpPerspective``) and ``gl`` (moderngl: the plane drawn once
per view with additive blending as the stencil count). A ``conservative`` mode
tests each voxel's whole projected footprint (through summed-area tables), so
that the hull provably contains the subject. ``octree`` (the default of
``visual_hull``) carves the same voxels coarse to fine: cubic cells are classified
from each silhouette's summed-area table as empty, full or split, down to the
voxels, where the sweep's own test decides; its cost grows with the hull's surface.
The paper's 3D hole filling closes cavities afterwards.

Frames: world metres, +Y up. ``occupancy[i, j, k]`` is the voxel spanning
``origin + [i, j, k] * voxel_size`` to ``+ voxel_size``.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass

import numpy as np

from avatar_steps.cameras import Camera


@dataclass
class Grid:
    """A box of cubic voxels: ``origin`` (3,) metres, ``voxel_size`` metres, ``shape`` (nx, ny, nz)."""

    origin: np.ndarray
    voxel_size: float
    shape: tuple

    def centers(self, axis: int) -> np.ndarray:
        """Voxel-centre coordinates along one axis (metres)."""
        return self.origin[axis] + (np.arange(self.shape[axis]) + 0.5) * self.voxel_size


@dataclass
class Hull:
    occupancy: np.ndarray  # bool [nx, ny, nz]
    grid: Grid
    count: np.ndarray | None = None  # uint8 [nx, ny, nz]: views that see foreground (the stencil)


# ---------------------------------------------------------------- the box
def silhouette_box(cameras: list[Camera], masks: list[np.ndarray], margin_px: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (lo, hi) of the intersection of the silhouettes' frustums.

    Each view contributes the four half-spaces through its centre and the edges
    of the bounding rectangle of its silhouette (grown by ``margin_px``), and
    z_cam > 0; the box of that convex polytope comes from six linear programs.
    It contains every point that projects into all silhouettes.
    """
    from scipy.optimize import linprog

    A, b = [], []
    for cam, m in zip(cameras, masks):
        x0, y0, x1, y1 = _mask_bounds(m)
        if x1 < x0:
            raise ValueError(f"view {cam.id}: empty silhouette")
        u0, u1 = x0 - 0.5 - margin_px, x1 + 0.5 + margin_px
        v0, v1 = y0 - 0.5 - margin_px, y1 + 0.5 + margin_px
        P = cam.P
        # u >= u0  <=>  (P0 - u0 P2) . X >= 0 (for points in front); linprog wants A x <= b.
        for row in (P[0] - u0 * P[2], u1 * P[2] - P[0], P[1] - v0 * P[2], v1 * P[2] - P[1], P[2] - 0.05 * np.array([0, 0, 0, 1.0])):
            A.append(-row[:3])
            b.append(row[3])
    A, b = np.array(A), np.array(b)
    lo, hi = np.zeros(3), np.zeros(3)
    for ax in range(3):
        for sign, out in ((1.0, lo), (-1.0, hi)):
            c = np.zeros(3)
            c[ax] = sign
            res = linprog(c, A_ub=A, b_ub=b, bounds=[(-100, 100)] * 3, method="highs")
            if res.status != 0:
                raise ValueError("the silhouettes' frustums do not intersect: cameras and masks disagree")
            out[ax] = res.x[ax]
    return lo, hi


def _mask_bounds(m: np.ndarray) -> tuple[int, int, int, int]:
    """First and last foreground column and row (x0, y0, x1, y1); x1 < x0 when empty."""
    import cv2

    m = np.ascontiguousarray(m)
    bx, by, bw, bh = cv2.boundingRect(m.view(np.uint8) if m.dtype == bool else (m != 0).view(np.uint8))
    return bx, by, bx + bw - 1, by + bh - 1


def make_grid(lo, hi, resolution: int, pad_voxels: int = 1) -> Grid:
    """Cubic voxels, ``resolution`` of them along the box's longest side, plus a pad."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    vs = float((hi - lo).max()) / resolution
    shape = np.ceil((hi - lo) / vs - 1e-9).astype(int) + 2 * pad_voxels
    centre = 0.5 * (lo + hi)
    origin = centre - 0.5 * shape * vs
    return Grid(origin, vs, tuple(int(s) for s in shape))


# ---------------------------------------------------------------- the plane sweep
def plane_matrix(grid: Grid, j: int) -> np.ndarray:
    """(4, 3) map from plane pixel ``[a, b, 1]`` (a = z index, b = x index) to the voxel centre, homogeneous."""
    vs = grid.voxel_size
    o = grid.origin
    y = o[1] + (j + 0.5) * vs
    return np.array([
        [0.0, vs, o[0] + 0.5 * vs],
        [0.0, 0.0, y],
        [vs, 0.0, o[2] + 0.5 * vs],
        [0.0, 0.0, 1.0],
    ])


def _undistorted(cameras, masks):
    """Masks resampled to distortion-free pinhole images (the sweep needs homographies)."""
    import cv2

    out_c, out_m = [], []
    for c, m in zip(cameras, masks):
        if c.dist is not None and np.any(c.dist):
            m = cv2.undistort(m.astype(np.uint8), c.K, np.asarray(c.dist, float)) > 0
            c = Camera(c.id, c.width, c.height, c.K, c.R, c.t, None)
        out_c.append(c)
        out_m.append(m)
    return out_c, out_m


def carve_cpu(cameras: list[Camera], masks: list[np.ndarray], grid: Grid) -> np.ndarray:
    """Plane sweep on the CPU: count[i, j, k] of views whose silhouette covers the voxel centre.

    Each plane warps every silhouette through its homography (nearest pixel,
    pixel centres at integers). Views after the first are warped only over the
    bounding rectangle of the voxels still alive on that plane, which gives the
    same count wherever it can still reach ``len(cameras)``.
    """
    import cv2

    cameras, masks = _undistorted(cameras, masks)
    nx, ny, nz = grid.shape
    count = np.zeros((nx, ny, nz), np.uint8)
    order = _sweep_order(cameras)
    cameras = [cameras[v] for v in order]
    m8 = [np.ascontiguousarray(masks[v], dtype=np.uint8) for v in order]
    # All plane homographies at once: H[j, v] maps plane pixel (a, b, 1) of plane j to view v.
    P = np.stack([c.P for c in cameras])
    A = np.stack([plane_matrix(grid, j) for j in range(ny)])
    H = np.einsum("vik,jkl->jvil", P, A)
    # The warps are small: OpenCV's own worker threads cost more than they give here.
    saved = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        _sweep_planes(range(ny), H, m8, count)
    finally:
        cv2.setNumThreads(saved)
    return count


def _sweep_order(cameras) -> list[int]:
    """Views in sweep order: the first, then the one seeing it most side-on, then the rest.

    Two near-orthogonal views shrink a plane's live region the most, so the
    remaining views are warped over a small rectangle. The count is the same
    in any order.
    """
    if len(cameras) < 3:
        return list(range(len(cameras)))
    axes = np.array([c.R[2] for c in cameras], np.float64)
    side = int(np.argmin(np.abs(axes @ axes[0])))
    return [0, side] + [v for v in range(1, len(cameras)) if v != side]


def _sweep_planes(planes, H, m8, count) -> None:
    import cv2

    nx, _, nz = count.shape
    n = len(m8)
    flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    for j in planes:
        r0, c0, h, w = 0, 0, nx, nz  # region of interest on the plane: rows = x index, cols = z index
        acc = np.zeros((h, w), np.uint8)
        for v in range(n):
            Hv = H[j, v]
            if r0 or c0:
                Hv = Hv.copy()
                Hv[:, 2] += Hv[:, 0] * c0 + Hv[:, 1] * r0
            cv2.add(acc, cv2.warpPerspective(m8[v], Hv, (w, h), flags=flags, borderValue=0), dst=acc)
            if v == n - 1:
                break
            if v in (0, 1, 3):  # the live region shrinks most over the first views
                bx, by, bw, bh = cv2.boundingRect((acc == v + 1).view(np.uint8))
                if bw == 0:
                    break
                if (bx, by, bw, bh) != (0, 0, w, h):
                    count[r0:r0 + h, j, c0:c0 + w] = acc
                    acc = acc[by:by + bh, bx:bx + bw].copy()
                    r0, c0, h, w = r0 + by, c0 + bx, bh, bw
        count[r0:r0 + h, j, c0:c0 + w] = acc


def _sat(mask: np.ndarray) -> np.ndarray:
    """Summed-area table with a zero row and column in front: S[r, c] = sum(mask[:r, :c])."""
    import cv2

    return cv2.integral(mask.astype(np.uint8), sdepth=cv2.CV_32S)


def carve_conservative(cameras: list[Camera], masks: list[np.ndarray], grid: Grid) -> np.ndarray:
    """Count of views in which some foreground pixel lies in the voxel's projected footprint.

    The footprint is the bounding rectangle of the voxel's eight projected
    corners, so a voxel is carved only when a whole rectangle around its image
    is background in some view: the hull contains every point that projects
    into all silhouettes. Summed-area tables make each test O(1).
    """
    cameras, masks = _undistorted(cameras, masks)
    nx, ny, nz = grid.shape
    vs = grid.voxel_size
    xs = grid.origin[0] + np.arange(nx + 1) * vs
    zs = grid.origin[2] + np.arange(nz + 1) * vs
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    count = np.zeros((nx, ny, nz), np.uint8)
    for cam, m in zip(cameras, masks):
        S = _sat(m).astype(np.int64)
        W, Hh = cam.width, cam.height
        P = cam.P
        # Project corner layer by layer; a voxel's footprint spans layers j and j + 1.
        base = P[:, 0, None, None] * X + P[:, 2, None, None] * Z + P[:, 3, None, None]
        prev = None
        for j in range(ny + 1):
            y = grid.origin[1] + j * vs
            h = base + P[:, 1, None, None] * y
            with np.errstate(divide="ignore", invalid="ignore"):
                u = h[0] / h[2]
                v = h[1] / h[2]
            cur = _cell_range(u, v)
            if prev is not None:
                umin = np.minimum(prev[0], cur[0])
                umax = np.maximum(prev[1], cur[1])
                vmin = np.minimum(prev[2], cur[2])
                vmax = np.maximum(prev[3], cur[3])
                count[:, j - 1, :] += _footprint_hits(S, umin, umax, vmin, vmax, W, Hh).astype(np.uint8)
            prev = cur
    return count


def _footprint_hits(S, umin, umax, vmin, vmax, W, H) -> np.ndarray:
    """Whether the pixel rectangle touched by ``[umin, umax] x [vmin, vmax]`` holds foreground.

    Pixel p covers [p - 0.5, p + 0.5): touched pixels are floor(x + 0.5), clipped to the
    image. A corner on the camera's centre plane (0 / 0, NaN) leaves the footprint
    unbounded: the whole image. ``S`` is the silhouette's summed-area table (``_sat``).
    """
    with np.errstate(invalid="ignore"):
        bad = np.isnan(umin + umax + vmin + vmax)
    if bad.any():
        umin, umax, vmin, vmax = (np.where(bad, x, a) for x, a in ((-np.inf, umin), (np.inf, umax), (-np.inf, vmin), (np.inf, vmax)))
    c0 = np.clip(np.floor(umin + 0.5), 0, W).astype(np.int64)
    c1 = np.clip(np.floor(umax + 0.5) + 1, 0, W).astype(np.int64)
    r0 = np.clip(np.floor(vmin + 0.5), 0, H).astype(np.int64)
    r1 = np.clip(np.floor(vmax + 0.5) + 1, 0, H).astype(np.int64)
    return (S[r1, c1] - S[r0, c1] - S[r1, c0] + S[r0, c0]) > 0


def _cell_range(u, v):
    """Per-cell min/max over the four corners of each (nx, nz) cell of a corner layer."""
    def mn(a):
        return np.minimum(np.minimum(a[:-1, :-1], a[1:, :-1]), np.minimum(a[:-1, 1:], a[1:, 1:]))

    def mx(a):
        return np.maximum(np.maximum(a[:-1, :-1], a[1:, :-1]), np.maximum(a[:-1, 1:], a[1:, 1:]))

    return mn(u), mx(u), mn(v), mx(v)


# ---------------------------------------------------------------- coarse to fine
def carve_octree(cameras: list[Camera], masks: list[np.ndarray], grid: Grid, conservative: bool = False) -> np.ndarray:
    """The visual hull coarse to fine: an octree carve, occupancy (bool [nx, ny, nz]).

    Cubic cells of ``s`` voxels (``s`` a power of two, from a root size down to 1)
    are classified view by view (views in ``_sweep_order``): *empty* when in that
    view no voxel of the cell can be foreground (the cell is dropped at once, no
    later view looks at it), *full* when every voxel of it is foreground (that view
    is not tested again for the cell's descendants), otherwise *undecided*. The root
    cells are classified by the first two views only (``_ROOT_VIEWS``): a view that
    skips a level leaves the cell undecided for it, so its children are tested. A cell
    full in every view is in; the undecided ones split into their 8 children. At
    voxel size the test is the sweep's own, so the result is the same hull:

    - ``conservative=False``: the voxel centre's nearest pixel (pixel centres at
      integers), as ``carve_cpu`` samples it: equal to ``carve_cpu(...) >= len(cameras)``
      up to exact half-pixel rounding ties (the two round ``x.5`` computed a few
      ulps apart);
    - ``conservative=True``: the bounding rectangle of the 8 projected corners
      against the summed-area table, with the very float expressions of
      ``carve_conservative``: identical to ``carve_conservative(...) >= len(cameras)``.

    Classification: the summed-area table of the silhouette over a rectangle that
    contains the cell's projection. The cell centre is projected once, to ``c``;
    every point the cell samples (its voxel centres, or in footprint mode all of
    it) lies in a cube of half-extent ``e`` around the centre, and projects within
    ``R_u = k_u e / (z_c - e |R[2]|_1)`` and ``R_v = k_v e / (...)`` pixels of ``c``
    along u and v (``z_c - e |R[2]|_1``: the least depth over the cube, exact;
    ``k_u``, ``k_v`` from K and the rotation over the grid's box, see
    ``_radius_constants``). Every pixel that a voxel of the cell samples (its
    nearest pixel, ties either way) or that its footprint touches lies in
    ``[floor(c - R + 0.5), floor(c + R + 0.5)]`` along each image axis: no
    foreground there means *empty*; all foreground and inside the silhouette's
    bounding box (the table has a ring of background around that box) means
    *full*. Both are conservative, so the result is that of testing every voxel.
    A view whose camera the grid's box reaches behind (or within 1 mm of its
    centre plane) classifies no cell; its voxels are all tested exactly. Cost
    grows with the cells near the hull's surface, about N^2, not with the volume.

    Grids of any shape: the root cells cover the next multiple of the root size
    (the octree's root padded); a cell reaching past the grid is split rather than
    filled and children wholly outside it are dropped. ``count`` (the stencil of the
    sweeps) is not produced.
    """
    cameras, masks = _undistorted(cameras, masks)
    shape = np.array(grid.shape, np.int64)
    if not cameras or np.any(shape <= 0):
        return np.zeros(tuple(int(s) for s in shape), bool)
    order = _sweep_order(cameras)
    cameras = [cameras[v] for v in order]
    masks = [masks[v] for v in order]
    tables = _SilhouetteTables(masks)
    if tables.empty:
        return np.zeros(tuple(int(s) for s in shape), bool)
    n_views = len(cameras)
    vs = float(grid.voxel_size)
    origin = np.asarray(grid.origin, np.float64)

    nx, ny, nz = (int(n) for n in shape)
    root = 1
    while -(-nx // root) * -(-ny // root) * -(-nz // root) > _OCTREE_TOP_CELLS:
        root *= 2
    tops = tuple(-(-n // root) for n in (nx, ny, nz))  # root cells along each axis
    padded = np.array(tops, np.int64) * root
    clipped = tuple(padded.tolist()) != (nx, ny, nz)
    occ = np.zeros(nx * ny * nz, bool)  # flat, [x, y, z] order
    flat_strides = np.array([ny * nz, nz, 1], np.float64)

    P, radii, rz1, zmax = _view_constants(cameras, origin, padded * vs)
    # The windows' float slack: e pixels at any depth up to zmax, folded into the radii.
    slack = (_SilhouetteTables.e * zmax)[:, None, None]
    if conservative:
        footprint = _FootprintTest(cameras, masks, grid, padded)

    # The root cells as homogeneous float indices (i, j, k, 1): children are 2 * X + offset.
    X = _root_cells(tops)
    need = np.ones((n_views, X.shape[1]), bool)  # need[v, c]: view v not yet known full for cell c
    blind = (~np.all(np.isfinite(radii), axis=1)).tolist()
    s = root
    while True:
        Ms = np.diag([s * vs, s * vs, s * vs, 1.0])
        Ms[:3, 3] = origin + 0.5 * s * vs
        A = P @ Ms  # per view (3, 4): cell index -> homogeneous pixel of the cell centre
        if s > 1:  # ... in crop coordinates for the windows (voxels are rounded as the sweep rounds)
            A[:, :2] += tables.fold[:, :, None] * A[:, 2:3]
        A = list(A)
        ext = (0.5 * s if conservative else 0.5 * (s - 1)) * vs  # half-extent of what a cell samples
        with np.errstate(invalid="ignore"):  # inf * 0 for blind views at voxel size: unused
            rads = list(radii[:, :, None] * ext + slack)
        dzs = (rz1 * ext).tolist()
        alive = np.ones(X.shape[1], bool)
        for v in range(n_views):
            if s > 1 and (blind[v] or (s == root and v >= _ROOT_VIEWS)):
                continue
            idx = (need[v] & alive).nonzero()[0] if v else need[v].nonzero()[0]
            if idx.size == 0:
                continue
            # The cells tested are alive and need view v: they stay alive unless empty, and
            # need it further unless full.
            if s == 1 and conservative:
                alive[idx] = footprint.hits(v, np.take(X[:3], idx, axis=1).astype(np.intp))
                continue
            # (np.take keeps the gathered columns C-ordered: the matmul then runs in BLAS)
            h = A[v] @ (X if idx.size == X.shape[1] else np.take(X, idx, axis=1))
            if s == 1:
                alive[idx] = tables.sample(v, h)
                continue
            kept, need[v, idx] = tables.classify(v, h, rads[v], dzs[v])
            alive[idx] = kept
        if s == 1:
            occ[(flat_strides @ np.compress(alive, X[:3], axis=1)).astype(np.intp)] = True
            break
        undecided = need.any(axis=0)
        if clipped:  # a cell reaching past the grid is split, even when full, and its outer children dropped
            undecided |= np.any((X[:3] + 1.0) * s > shape[:, None], axis=0)
        full = alive & ~undecided
        if full.any():
            base = (flat_strides @ np.compress(full, X[:3], axis=1)).astype(np.intp) * s
            a = np.arange(s)
            block = ((a[:, None, None] * shape[1] + a[None, :, None]) * shape[2] + a[None, None, :]).ravel()
            occ[(base[:, None] + block[None, :]).ravel()] = True
        split = alive & undecided
        # Children grouped by their offset (8 runs of the split cells): long inner loops.
        X = (2.0 * X.compress(split, axis=1)[:, None, :] + _CHILDREN[:, :, None]).reshape(4, -1)
        parents = need.compress(split, axis=1)
        need = np.empty((n_views, 8, parents.shape[1]), bool)
        need[:] = parents[:, None, :]
        need = need.reshape(n_views, -1)
        s //= 2
        if clipped:
            inside = np.all(X[:3] * s < shape[:, None], axis=0)
            if not inside.all():
                X, need = X.compress(inside, axis=1), need.compress(inside, axis=1)
    return occ.reshape(tuple(int(n) for n in shape))


@functools.lru_cache(maxsize=16)
def _root_cells(tops: tuple[int, int, int]) -> np.ndarray:
    """(4, n) homogeneous indices (i, j, k, 1) of the root cells, read-only (shared by calls)."""
    X = np.ones((4, tops[0] * tops[1] * tops[2]))
    X[:3] = np.indices(tops).reshape(3, -1)
    X.flags.writeable = False
    return X


# Root cell size of the octree: the smallest power of two that leaves at most this many
# root cells (fewer, larger ones cost levels; more cost tests the root would have saved).
_OCTREE_TOP_CELLS = 4096
# Views that classify the root cells: the sweep order's first two (near-orthogonal) drop
# most of the root, which is mostly empty space; each further view would spend a whole call
# on the few hundred cells left, and tests their children at the next level instead.
_ROOT_VIEWS = 2
# Children of a cell in homogeneous index form: 2 * (i, j, k, 1) + (di, dj, dk, -1).
_CHILDREN = np.vstack([np.indices((2, 2, 2)).reshape(3, 8), -np.ones((1, 8))])


_CUBE_CORNERS = np.indices((2, 2, 2)).reshape(3, 8).T.astype(np.float64)


def _view_constants(cameras, origin, size):
    """Per view: the projection ``Camera.P`` stacked (V, 3, 4), and ``_radius_constants``'s
    radii, ``|R[2]|_1`` and greatest depth."""
    K = np.array([c.K for c in cameras], np.float64)
    R = np.array([c.R for c in cameras], np.float64)
    t = np.array([c.t for c in cameras], np.float64)
    return (np.stack([c.P for c in cameras]),) + _radius_constants(K, R, t, origin, size)


def _radius_constants(K, R, t, origin, size):
    """Per view (stacked intrinsics K, rotations R, translations t), the pixel radii (along u
    and v) of a cube of half-extent 1 around a point of the box ``origin + [0, size]``, times
    its least depth, ``|R[2]|_1``, and the box's greatest depth.

    For a point of the cube, ``x_cam`` moves by ``R @ d`` with ``|d|_inf <= 1``, so the
    normalised coordinate ``a = x / z`` moves by ``(R[0] - a_c R[2]) . d / z``, at most
    ``|R[0] - a_c R[2]|_1 / z_min`` (``a_c`` the centre's, ``z_min`` the least depth over
    the cube, ``z_c - |R[2]|_1``); that norm is convex in ``a_c``, so its largest value
    over the box is at the box's extreme ``a`` (a linear-fractional map: at a corner). Then
    ``u = fx a + skew b + cx`` and ``v = fy b + cy``. A view whose camera the box comes
    within 1 mm of (or reaches behind) gets infinite radii: it classifies nothing.
    """
    corners = origin + np.asarray(size, np.float64) * _CUBE_CORNERS
    xc = corners @ R.transpose(0, 2, 1) + t[:, None]                         # (V, 8, 3)
    z = xc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ab = xc[..., :2] / z[..., None]                                      # (V, 8, 2)
    ext = np.stack([ab.min(axis=1), ab.max(axis=1)], axis=1)                 # (V, 2 ends, 2 axes)
    # |R[axis] - a R[2]|_1 at both ends of a's range, the larger one.
    norms = np.abs(R[:, None, :2, :] - ext[..., None] * R[:, None, None, 2, :]).sum(axis=3).max(axis=1)  # (V, 2)
    ku = np.abs(K[:, 0, 0]) * norms[:, 0] + np.abs(K[:, 0, 1]) * norms[:, 1]
    kv = np.abs(K[:, 1, 1]) * norms[:, 1]
    radii = np.stack([ku, kv], axis=1) * (1.0 + 1e-9)
    radii[~np.all(z > 1e-3, axis=1)] = np.inf
    return radii, np.abs(R[:, 2]).sum(axis=1), z.max(axis=1)


_BUFFERS = threading.local()


def _reused_buffer(name: str, n: int, dtype) -> np.ndarray:
    """A flat array of ``n`` values of ``dtype``, kept per thread from one call to the next.

    The octree's tables (a few MB) are written anew by every carve: in fresh memory each
    4 KiB page costs a fault when first touched (about 600 faults, 15 % of a 128^3 carve
    here), in reused memory nothing. The contents are not kept, only the memory.
    """
    pool = _BUFFERS.__dict__
    nbytes = max(int(n), 1) * np.dtype(dtype).itemsize
    buf = pool.get(name)
    if buf is None or buf.size < nbytes:
        buf = pool[name] = np.empty(nbytes, np.uint8)
    return buf[:nbytes].view(dtype)


def _foreground_box(m8):
    """A rectangle (x, y, w, h) holding every foreground pixel of the uint8 mask: its columns to
    multiples of 8 when the rows are (one test per 8 pixels), else cv2.boundingRect's."""
    import cv2

    if m8.shape[1] % 8 == 0 and m8.flags.c_contiguous:
        x, y, w, h = cv2.boundingRect((m8.view(np.uint64) != 0).view(np.uint8))
        return 8 * x, y, 8 * w, h
    return cv2.boundingRect(m8)


class _SilhouetteTables:
    """Each view's summed-area table of its silhouette's box (``_foreground_box``) with a
    ring of background, for the windows, and what its voxel samples read.

    Outside the box a silhouette has no foreground, so a window clipped to the ringed box
    has the same foreground count, and one reaching past the box holds a ring pixel, hence
    is never all foreground. The tables share one flat buffer, each from a whole row of its
    own width. Voxel samples, clipped to the ringed box, read the mask itself where the ring
    lies in the image, else a ringed copy of the box.
    """

    def __init__(self, masks):
        import cv2

        m8s = []
        for m in masks:
            m = np.ascontiguousarray(m)
            m8s.append(m.view(np.uint8) if m.dtype == bool else (m != 0).view(np.uint8))
        rects = [_foreground_box(m) for m in m8s]
        self.empty = any(w == 0 for _, _, w, _ in rects)  # a silhouette without foreground
        # Where the ring lies in the image it is the mask's own (background: the box holds all
        # the foreground): the table is the integral of that window and the samples read the
        # mask. A box at the image's edge is copied with a ring of zeros.
        inside = [x >= 1 and y >= 1 and x + w < m.shape[1] and y + h < m.shape[0] for m, (x, y, w, h) in zip(m8s, rects)]
        rows_s, ns = [], 0
        for _, _, bw, bh in rects:
            rows_s.append(-(-ns // (bw + 3)))  # first row of the table, in rows of its width
            ns = (rows_s[-1] + bh + 3) * (bw + 3)
        self.sat = _reused_buffer("octree tables", ns, np.int32)
        nc = sum((w + 2) * (h + 2) for (_, _, w, h), i in zip(rects, inside) if not i)
        stack = _reused_buffer("octree crops", nc, np.uint8)
        self.crops, self.stride, s_off, at = [], [], [], 0
        saved = cv2.getNumThreads()
        cv2.setNumThreads(1)  # small images: OpenCV's worker threads cost more than they give
        try:
            for m, (x, y, w, h), rs, ins in zip(m8s, rects, rows_s, inside):
                if ins:
                    ringed = m[y - 1:y + h + 1, x - 1:x + w + 1]
                    self.crops.append(m.reshape(-1))
                    self.stride.append(m.shape[1])
                    s_off.append((0.5, 0.5))
                else:
                    ringed = stack[at:at + (w + 2) * (h + 2)].reshape(h + 2, w + 2)
                    cv2.copyMakeBorder(m[y:y + h, x:x + w], 1, 1, 1, 1, cv2.BORDER_CONSTANT, dst=ringed, value=0)
                    self.crops.append(stack[at:])
                    self.stride.append(w + 2)
                    s_off.append((1.5 - x, 1.5 - y))
                    at += ringed.size
                cv2.integral(ringed, self.sat[rs * (w + 3):(rs + h + 3) * (w + 3)].reshape(h + 3, w + 3),
                             sdepth=cv2.CV_32S)
        finally:
            cv2.setNumThreads(saved)
        self.itype = np.int32 if max(ns, max(m.size for m in m8s)) < 2 ** 31 else np.int64  # indices
        # Per view: its table as a flat view from its first row, its row length, and where the
        # windows end (the ring's last column and row).
        self.sats = [self.sat[rs * (bw + 3):] for (_, _, bw, _), rs in zip(rects, rows_s)]
        self.sat_stride = [bw + 3 for _, _, bw, _ in rects]
        self.last = [(float(bw + 1), float(bh + 1)) for _, _, bw, bh in rects]
        # Image pixel (u, v) + fold = ringed crop coordinate + 0.5: pixel centres at integers,
        # ring at crop column and row 0. ``carve_octree`` folds it into the projections.
        self.fold = np.array([(1.5 - x, 1.5 - y) for x, y, _, _ in rects], np.float64)
        # Voxel samples: the nearest pixel, clipped to the ring, per view (axes, 1) in image pixels.
        self.s_lo = np.array([(x - 1, y - 1) for x, y, _, _ in rects], np.float64)[..., None]
        self.s_hi = np.array([(x + w, y + h) for x, y, w, h in rects], np.float64)[..., None]
        self.s_off = np.array(s_off, np.float64)[..., None]  # ... then into what the samples read

    e = 1e-6  # pixels: float slack of the projections, windows grow by it (``carve_octree``)

    def sample(self, v, h):
        """Whether each voxel centre (homogeneous pixels ``h`` (3, m) in view v, the fold not
        applied: rounded as the sweep rounds) hits foreground. Off the crop: the ring."""
        with np.errstate(divide="ignore", invalid="ignore"):  # a centre on the camera's plane: off the image
            c = h[:2] / h[2]
            np.clip(c, self.s_lo[v], self.s_hi[v], out=c)
            c += self.s_off[v]
            pix = c.astype(self.itype)
        return self.crops[v].take(pix[1] * self.stride[v] + pix[0], mode="clip") != 0

    def classify(self, v, h, rad, dz):
        """(not empty, not full) of cells whose centres project to ``h`` (3, m) in view v (the
        fold applied), every pixel they sample within ``rad / (depth - dz)`` (``rad`` (2, 1):
        along u and v, the float slack included) of the centre's. The window's foreground
        count from the summed-area table: 0 is empty, its area is full."""
        c = h[:2] / h[2]
        r = h[2] - dz
        r = rad / r
        q = np.empty((2, 2, r.shape[1]))  # axes (x, y) x ends (lo, hi): the window's first and last pixel
        np.subtract(c, r, out=q[:, 0])
        np.add(c, r, out=q[:, 1])
        np.maximum(q, 0.0, out=q)
        xmax, ymax = self.last[v]
        np.minimum(q[0], xmax, out=q[0])
        np.minimum(q[1], ymax, out=q[1])
        qi = q.astype(self.itype)
        qi[:, 1] += 1  # the window is [first, last + 1) along each axis
        rows = qi[1] * self.sat_stride[v]
        t = self.sats[v].take(rows[:, None] + qi[0][None], mode="clip")  # (y end, x end, m)
        fg = t[1, 1] - t[0, 1] - t[1, 0] + t[0, 0]
        d = qi[:, 1] - qi[:, 0]
        return fg != 0, fg != d[0] * d[1]


class _FootprintTest:
    """The voxel test of ``carve_conservative`` for a list of voxels, float for float.

    Corner ``(i, j, k)`` projects as ``base[i, k] + P[:, 1] * y[j]`` with
    ``base = P[:, 0] * x + P[:, 2] * z + P[:, 3]`` exactly as the sweep forms it, so
    each voxel's footprint rectangle, hence its hit, is the same bit for bit.
    """

    def __init__(self, cameras, masks, grid, padded):
        vs = grid.voxel_size
        xs = grid.origin[0] + np.arange(padded[0] + 1) * vs
        zs = grid.origin[2] + np.arange(padded[2] + 1) * vs
        ys = grid.origin[1] + np.arange(padded[1] + 1) * vs
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        self.nz1 = padded[2] + 1
        self.cams = cameras
        self.sats = [_sat(m).astype(np.int64) for m in masks]
        self.X, self.Z, self.ys = X, Z, ys
        self.base = [None] * len(cameras)
        self.yterm = [None] * len(cameras)

    def hits(self, v: int, ijk: np.ndarray) -> np.ndarray:
        if self.base[v] is None:
            P = self.cams[v].P
            base = P[:, 0, None, None] * self.X + P[:, 2, None, None] * self.Z + P[:, 3, None, None]
            self.base[v] = base.reshape(3, -1)
            self.yterm[v] = P[:, 1, None] * self.ys[None, :]
        i, j, k = ijk
        f = i * self.nz1 + k
        f4 = f[None, :] + np.array([0, self.nz1, 1, self.nz1 + 1])[:, None]  # (4, m): corners in x and z
        b = self.base[v][:, f4]                                                 # (3, 4, m)
        y = self.yterm[v][:, j[None, :] + np.array([[0], [1]])]                 # (3, 2, m)
        h = (b[:, :, None, :] + y[:, None, :, :]).reshape(3, 8, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = h[0] / h[2]
            w = h[1] / h[2]
        cam = self.cams[v]
        W, Hh = cam.width, cam.height
        return _footprint_hits(self.sats[v], u.min(0), u.max(0), w.min(0), w.max(0), W, Hh)


# ---------------------------------------------------------------- GPU backend
_GL_VS = """
#version 330
uniform ivec2 tile;      // plane size in pixels: (nz, nx)
uniform int tiles_per_row;
in vec2 in_corner;       // 0..1 quad corner
flat out int v_plane;
void main() {
    int p = gl_InstanceID;
    v_plane = p;
    vec2 off = vec2(p % tiles_per_row, p / tiles_per_row) * vec2(tile);
    vec2 px = off + in_corner * vec2(tile);
    gl_Position = vec4(px / vec2(textureSize_atlas()) * 2.0 - 1.0, 0.0, 1.0);
}
"""


def _gl_program(ctx, atlas_size):
    vs = _GL_VS.replace("textureSize_atlas()", f"ivec2({atlas_size[0]}, {atlas_size[1]})")
    fs = """
#version 330
uniform sampler2D mask;      // the silhouette, R8, row 0 = image row 0
uniform mat4 P;              // rows 0..2: K [R|t]
uniform ivec2 tile;
uniform int tiles_per_row;
uniform vec3 origin;
uniform float vs;
uniform ivec2 image_size;
flat in int v_plane;
out vec4 out_count;
void main() {
    ivec2 off = ivec2(v_plane % tiles_per_row, v_plane / tiles_per_row) * tile;
    vec2 ab = gl_FragCoord.xy - vec2(off);          // (a + 0.5, b + 0.5): a = z index, b = x index
    vec4 X = vec4(origin.x + ab.y * vs, origin.y + (float(v_plane) + 0.5) * vs, origin.z + ab.x * vs, 1.0);
    vec4 h = P * X;
    if (h.z <= 0.0) discard;
    ivec2 uv = ivec2(floor(h.xy / h.z + 0.5));
    if (uv.x < 0 || uv.y < 0 || uv.x >= image_size.x || uv.y >= image_size.y) discard;
    if (texelFetch(mask, uv, 0).r < 0.5) discard;
    out_count = vec4(1.0 / 255.0);                 // additive blending: the stencil count
}
"""
    return ctx.program(vertex_shader=vs, fragment_shader=fs)


def carve_gl(cameras: list[Camera], masks: list[np.ndarray], grid: Grid) -> np.ndarray:
    """The paper's GPU plane sweep through moderngl: per-view count by additive blending.

    Every carving plane is a tile of one atlas framebuffer; each view is drawn
    once over all planes (instancing), each fragment a voxel centre that
    samples the view's silhouette by projective texturing and adds one to the
    count where it is foreground. One read-back gives the whole volume.
    """
    from avatar_steps.render import context

    cameras, masks = _undistorted(cameras, masks)
    ctx = context()
    nx, ny, nz = grid.shape
    if len(cameras) > 255:
        raise ValueError("the GL backend counts at most 255 views")
    per_row = int(np.ceil(np.sqrt(ny * nx / nz)))
    per_row = max(1, min(per_row, ny))
    rows = int(np.ceil(ny / per_row))
    atlas = (per_row * nz, rows * nx)
    limit = ctx.info["GL_MAX_TEXTURE_SIZE"]
    if max(atlas) > limit:
        raise ValueError(f"grid {grid.shape} too large for one GL atlas ({atlas} > {limit})")
    prog = _gl_program(ctx, atlas)
    tex = ctx.texture(atlas, 1, dtype="f1")
    fbo = ctx.framebuffer(color_attachments=[tex])
    quad = ctx.buffer(np.array([0, 0, 1, 0, 0, 1, 1, 1], "f4").tobytes())
    vao = ctx.vertex_array(prog, [(quad, "2f", "in_corner")])
    fbo.use()
    fbo.viewport = (0, 0, *atlas)
    fbo.clear(0.0, 0.0, 0.0, 0.0)
    ctx.disable(ctx.DEPTH_TEST)
    ctx.enable(ctx.BLEND)
    ctx.blend_func = (ctx.ONE, ctx.ONE)
    ctx.blend_equation = ctx.FUNC_ADD
    prog["tile"].value = (nz, nx)
    prog["tiles_per_row"].value = per_row
    prog["origin"].value = tuple(float(x) for x in grid.origin)
    prog["vs"].value = float(grid.voxel_size)
    import moderngl

    for cam, m in zip(cameras, masks):
        mt = ctx.texture((cam.width, cam.height), 1, (np.ascontiguousarray(m, np.uint8) * 255).tobytes(), dtype="f1", alignment=1)
        mt.filter = (moderngl.NEAREST, moderngl.NEAREST)
        mt.use(0)
        prog["mask"].value = 0
        P4 = np.vstack([cam.P, [0, 0, 0, 1]])
        prog["P"].write(P4.T.astype("f4").tobytes())
        prog["image_size"].value = (cam.width, cam.height)
        vao.render(moderngl.TRIANGLE_STRIP, instances=ny)
        mt.release()
    ctx.disable(ctx.BLEND)
    data = np.frombuffer(tex.read(alignment=1), np.uint8).reshape(atlas[1], atlas[0])
    vao.release()
    quad.release()
    fbo.release()
    tex.release()
    prog.release()
    # Atlas tile (column p % per_row, row p // per_row) holds plane p as [b = x, a = z].
    t = data[: rows * nx].reshape(rows, nx, per_row, nz).transpose(0, 2, 1, 3).reshape(rows * per_row, nx, nz)[:ny]
    return np.ascontiguousarray(t.transpose(1, 0, 2))


# ---------------------------------------------------------------- the stage
def fill_holes(occupancy: np.ndarray) -> np.ndarray:
    """The paper's 3D hole filling: cavities not connected to the outside become inside.

    Empty components (6-connected, as ``binary_fill_holes``) that touch the box's border
    are outside; the others are filled. Two steps keep this cheap at 512^3 without
    changing the result:

    - only the bounding box of the occupancy plus a one-voxel border is examined: every
      empty voxel beyond it sees the grid's border along a straight empty line, and the
      (empty, connected) ring joins them all, so a component of the crop touches the
      crop's border exactly when its component in the whole grid touches the grid's;
    - large crops are labelled by blocks of 4^3 voxels (``_cavities_by_blocks``), which
      gives the same components as labelling every voxel.
    """
    out = np.array(occupancy, dtype=bool, copy=True)
    _fill_holes_inplace(out)
    return out


def _fill_holes_inplace(occ: np.ndarray) -> None:
    from scipy.ndimage import label

    if occ.ndim != 3 or not occ.any():
        return
    # Bounding box of the occupancy, grown by one voxel.
    xs = np.flatnonzero(occ.reshape(occ.shape[0], -1).any(axis=1))
    yz = occ.any(axis=0)
    ys, zs = np.flatnonzero(yz.any(axis=1)), np.flatnonzero(yz.any(axis=0))
    crop = tuple(slice(max(int(a[0]) - 1, 0), int(a[-1]) + 2) for a in (xs, ys, zs))
    size = np.array([s.stop - s.start for s in crop])
    if np.prod(size) <= _FILL_DIRECT:
        lab, n = label(~occ[crop])
        if n == 0:
            return
        border = np.concatenate([lab[[0, -1]].ravel(), lab[:, [0, -1]].ravel(), lab[:, :, [0, -1]].ravel()])
        outside = np.zeros(n + 1, bool)
        outside[border] = True
        outside[0] = True  # occupied
        if not outside.all():
            occ[crop] |= ~outside[lab]
        return
    # Padded with empty voxels to whole blocks: that only adds voxels next to the border.
    padded = np.zeros(tuple(-(-size // 4) * 4), bool)
    padded[: size[0], : size[1], : size[2]] = occ[crop]
    cavity = _cavities_by_blocks(padded)
    if cavity is not None:
        occ[crop] |= cavity[: size[0], : size[1], : size[2]]


_FILL_DIRECT = 1 << 21  # crops up to this many voxels are labelled directly


def _cavities_by_blocks(occ: np.ndarray, b: int = 4):
    """Empty voxels of ``occ`` not connected to its border (6-connected), or None if none.

    ``occ``'s shape is a multiple of ``b`` = 4. Empty blocks of ``b``^3 voxels are
    labelled on the block grid; the empty voxels of mixed blocks (some voxels
    occupied) are labelled within their block. Each of those components is a node of
    a graph, joined to another where the two meet across a shared block face (a full
    block holds no empty voxel), and node 0, the outside, is joined to every component
    on the border. The graph's components are those of the empty voxels.
    """
    from scipy.ndimage import generate_binary_structure, label
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nb = np.array(occ.shape) // b
    assert b == 4 and np.all(nb * b == occ.shape)
    p = np.ascontiguousarray(occ)
    words = p.view(np.uint32).reshape(nb[0], b, nb[1], b, nb[2])  # b = 4 voxels along z per word
    any_b = np.bitwise_or.reduce(np.bitwise_or.reduce(words, axis=3), axis=1) != 0
    all_b = np.bitwise_and.reduce(np.bitwise_and.reduce(words, axis=3), axis=1) == 0x01010101
    lab_e, n_e = label(~any_b)                     # empty blocks, on the block grid
    mi = np.flatnonzero(any_b & ~all_b)            # mixed blocks
    m = len(mi)
    bi, bj, bk = np.unravel_index(mi, tuple(nb))
    st = np.zeros((3, 3, 3, 3), bool)
    st[1] = generate_binary_structure(3, 1)        # connected within a block only
    loc, n_l = label(~p.reshape(nb[0], b, nb[1], b, nb[2], b)[bi, :, bj, :, bk, :], structure=st)  # (m, b, b, b)
    # Nodes: 0 outside, 1..n_l the pieces of mixed blocks, n_l + 1.. the empty-block components.
    lab_e_flat = lab_e.ravel()
    bid = np.full(int(np.prod(nb)), -1, np.int64)
    bid[mi] = np.arange(m)
    strides = np.array([nb[1] * nb[2], nb[2], 1])
    coords = (bi, bj, bk)
    src, dst = [], []

    def join(a, c):
        keep = (a > 0) & (c >= 0)
        # Faces mostly repeat one pair: keep only where a pair changes along the face.
        a, c = np.where(keep, a, 0), np.where(keep, c, -1)
        change = np.ones(a.shape, bool)
        change[:, 1:] = (a[:, 1:] != a[:, :-1]) | (c[:, 1:] != c[:, :-1])
        sel = keep & change
        src.append(a[sel])
        dst.append(c[sel])

    for d in range(3):
        first = loc.take(0, axis=1 + d).reshape(m, b * b)
        last = loc.take(b - 1, axis=1 + d).reshape(m, b * b)
        c = coords[d]
        for face, step, ok in ((last, 1, c + 1 < nb[d]), (first, -1, c > 0)):
            k = np.flatnonzero(ok)
            nbr = mi[k] + step * strides[d]
            if step == 1:  # mixed next to mixed: each pair once, from the lower block
                other = bid[nbr]
                mm = other >= 0
                partner = first[other[mm]]
                join(face[k[mm]], np.where(partner > 0, partner, -1))
            e = lab_e_flat[nbr]
            me = e > 0
            join(face[k[me]], np.broadcast_to((n_l + e[me])[:, None], (int(me.sum()), b * b)))
            edge = np.flatnonzero(~ok)  # a face on the border: the outside
            join(face[edge], np.zeros((len(edge), b * b), np.int64))
    # Empty blocks on the border are outside.
    faces = np.concatenate([lab_e[[0, -1]].ravel(), lab_e[:, [0, -1]].ravel(), lab_e[:, :, [0, -1]].ravel()])
    faces = np.unique(faces[faces > 0])
    src.append(n_l + faces)
    dst.append(np.zeros(len(faces), np.int64))
    a = np.concatenate(src).astype(np.int64)
    c = np.concatenate(dst).astype(np.int64)
    n = n_l + n_e + 1
    _, comp = connected_components(coo_matrix((np.ones(len(a), np.int8), (a, c)), shape=(n, n)), directed=False)
    cavity = comp != comp[0]
    if not cavity.any():
        return None
    out = np.zeros(p.shape, bool)
    o6 = out.reshape(nb[0], b, nb[1], b, nb[2], b)
    o6[bi, :, bj, :, bk, :] = cavity[loc]
    ce = np.flatnonzero((lab_e_flat > 0) & cavity[n_l + lab_e_flat])
    if len(ce):
        ei, ej, ek = np.unravel_index(ce, tuple(nb))
        o6[ei, :, ej, :, ek, :] = True
    return out


def visual_hull(
    cameras: list[Camera],
    masks: list[np.ndarray],
    resolution: int = 128,
    backend: str = "octree",
    conservative: bool = False,
    grid: Grid | None = None,
    fill: bool = True,
    margin_px: int = 0,
) -> Hull:
    """Carve the visual hull of ``masks`` seen by ``cameras``.

    Parameters
    ----------
    cameras, masks : the views; each mask (H, W) bool of its camera's size.
    resolution : voxels along the longest side of the silhouettes' box (32..512).
    backend : ``octree`` (coarse to fine, the default: the same voxels as ``cpu``), ``cpu``
        (the paper's plane sweep with OpenCV) or ``gl`` (the plane sweep in moderngl). The
        octree gives no ``count`` (the sweeps' stencil of views per voxel): ``Hull.count`` is None.
    conservative : test each voxel's whole footprint instead of its centre (``octree``: the
        same voxels as ``carve_conservative``, which the sweep backends use).
    grid : a given box instead of the silhouettes' box.
    fill : apply 3D hole filling.
    margin_px : grow every silhouette by this many pixels before carving, to tolerate a rough
        calibration (a few pixels of reprojection error would otherwise carve thin limbs away).
    """
    if len(cameras) != len(masks) or not cameras:
        raise ValueError("need one mask per camera and at least one view")
    for c, m in zip(cameras, masks):
        if m.shape != (c.height, c.width):
            raise ValueError(f"view {c.id}: mask {m.shape[::-1]} differs from camera {c.width}x{c.height}")
        if not m.any():
            raise ValueError(f"view {c.id}: empty silhouette")
    if margin_px > 0:
        import cv2

        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1,) * 2)
        masks = [cv2.dilate(m.astype(np.uint8), k) > 0 for m in masks]
    if grid is None:
        lo, hi = silhouette_box(cameras, masks)
        # The subject must be in front of every camera and in its frame: a camera pointing
        # elsewhere (a wrong rotation) would otherwise carve a hull of somewhere else.
        centre = 0.5 * (lo + hi)
        for c, m in zip(cameras, masks):
            uv, z = c.project(centre[None])
            x0, y0, x1, y1 = _mask_bounds(m)
            du, dv = max(x1 - x0, 1), max(y1 - y0, 1)
            if z[0] <= 0 or not (x0 - du <= uv[0, 0] <= x1 + du and y0 - dv <= uv[0, 1] <= y1 + dv):
                raise ValueError(f"view {c.id}: the subject seen by the other views is not in front of this camera, "
                                 "where its silhouette is (a wrong rotation or translation?)")
        grid = make_grid(lo, hi, resolution)
    count = None
    if backend == "octree":
        occ = carve_octree(cameras, masks, grid, conservative=conservative)
    elif backend not in ("cpu", "gl"):
        raise ValueError(f"unknown hull backend {backend!r} (octree, cpu or gl)")
    else:
        if conservative:
            count = carve_conservative(cameras, masks, grid)
        elif backend == "cpu":
            count = carve_cpu(cameras, masks, grid)
        else:
            count = carve_gl(cameras, masks, grid)
        occ = count >= len(cameras)
    if fill:
        _fill_holes_inplace(occ)  # occ is this call's own array
    return Hull(occ, grid, count)


def hull_mesh(occupancy: np.ndarray, origin, voxel_size: float):
    """Marching-cubes surface of the occupancy (vertices in world metres, faces)."""
    from skimage.measure import marching_cubes

    padded = np.pad(occupancy.astype(np.float32), 1)
    if padded.max() == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    verts, faces, _, _ = marching_cubes(padded, 0.5)
    # Padded index p is voxel p - 1, whose centre is origin + (p - 1 + 0.5) * voxel_size.
    verts = np.asarray(origin) + (verts - 0.5) * voxel_size
    return verts, faces.astype(np.int64)

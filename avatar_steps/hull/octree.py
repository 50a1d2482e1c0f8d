"""The visual hull coarse to fine: ``carve_octree``, the default backend of ``visual_hull``.

Cubic cells are classified from each silhouette's summed-area table as empty, full or split,
down to the voxels, where the sweep's own test decides; the result is the same hull as the
sweeps' and its cost grows with the hull's surface. The tables, the per-view constants and
the reused buffers are here.
"""

from __future__ import annotations

import functools
import threading

import numpy as np

from avatar_steps.cameras import Camera
from avatar_steps.hull.grid import Grid, undistorted
from avatar_steps.hull.sweep import footprint_hits, sat, sweep_order


# ---------------------------------------------------------------- coarse to fine
def carve_octree(cameras: list[Camera], masks: list[np.ndarray], grid: Grid, conservative: bool = False) -> np.ndarray:
    """The visual hull coarse to fine: an octree carve, occupancy (bool [nx, ny, nz]).

    Cubic cells of ``s`` voxels (``s`` a power of two, from a root size down to 1)
    are classified view by view (views in ``sweep_order``): *empty* when in that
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
    cameras, masks = undistorted(cameras, masks)
    shape = np.array(grid.shape, np.int64)
    if not cameras or np.any(shape <= 0):
        return np.zeros(tuple(int(s) for s in shape), bool)
    order = sweep_order(cameras)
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
    xc = corners @ R.transpose(0, 2, 1) + t[:, None]  # (V, 8, 3)
    z = xc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        ab = xc[..., :2] / z[..., None]  # (V, 8, 2)
    ext = np.stack([ab.min(axis=1), ab.max(axis=1)], axis=1)  # (V, 2 ends, 2 axes)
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
        inside = [
            x >= 1 and y >= 1 and x + w < m.shape[1] and y + h < m.shape[0] for m, (x, y, w, h) in zip(m8s, rects)
        ]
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
                    ringed = m[y - 1 : y + h + 1, x - 1 : x + w + 1]
                    self.crops.append(m.reshape(-1))
                    self.stride.append(m.shape[1])
                    s_off.append((0.5, 0.5))
                else:
                    ringed = stack[at : at + (w + 2) * (h + 2)].reshape(h + 2, w + 2)
                    cv2.copyMakeBorder(m[y : y + h, x : x + w], 1, 1, 1, 1, cv2.BORDER_CONSTANT, dst=ringed, value=0)
                    self.crops.append(stack[at:])
                    self.stride.append(w + 2)
                    s_off.append((1.5 - x, 1.5 - y))
                    at += ringed.size
                cv2.integral(
                    ringed, self.sat[rs * (w + 3) : (rs + h + 3) * (w + 3)].reshape(h + 3, w + 3), sdepth=cv2.CV_32S
                )
        finally:
            cv2.setNumThreads(saved)
        self.itype = np.int32 if max(ns, max(m.size for m in m8s)) < 2**31 else np.int64  # indices
        # Per view: its table as a flat view from its first row, its row length, and where the
        # windows end (the ring's last column and row).
        self.sats = [self.sat[rs * (bw + 3) :] for (_, _, bw, _), rs in zip(rects, rows_s)]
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
        self.sats = [sat(m).astype(np.int64) for m in masks]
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
        b = self.base[v][:, f4]  # (3, 4, m)
        y = self.yterm[v][:, j[None, :] + np.array([[0], [1]])]  # (3, 2, m)
        h = (b[:, :, None, :] + y[:, None, :, :]).reshape(3, 8, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = h[0] / h[2]
            w = h[1] / h[2]
        cam = self.cams[v]
        W, Hh = cam.width, cam.height
        return footprint_hits(self.sats[v], u.min(0), u.max(0), w.min(0), w.max(0), W, Hh)

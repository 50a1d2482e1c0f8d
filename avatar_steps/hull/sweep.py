"""The paper's plane sweep on the CPU (``carve_cpu``) and the conservative carve.

A carving plane sweeps the box along Y, one XZ plane of voxel centres after another; each
silhouette is warped onto the plane through the plane's homography (OpenCV
``warpPerspective``) and a per-voxel count of the views that see foreground is kept, as
the paper's stencil buffer does. ``carve_conservative`` tests each voxel's whole projected
footprint through summed-area tables (``sat``, ``footprint_hits``, which the octree's
footprint test shares), so that the hull provably contains the subject.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.cameras import Camera
from avatar_steps.hull.grid import Grid, plane_matrix, undistorted


def carve_cpu(cameras: list[Camera], masks: list[np.ndarray], grid: Grid) -> np.ndarray:
    """Plane sweep on the CPU: count[i, j, k] of views whose silhouette covers the voxel centre.

    Each plane warps every silhouette through its homography (nearest pixel,
    pixel centres at integers). Views after the first are warped only over the
    bounding rectangle of the voxels still alive on that plane, which gives the
    same count wherever it can still reach ``len(cameras)``.
    """
    import cv2

    cameras, masks = undistorted(cameras, masks)
    nx, ny, nz = grid.shape
    count = np.zeros((nx, ny, nz), np.uint8)
    order = sweep_order(cameras)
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


def sweep_order(cameras) -> list[int]:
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
                    count[r0 : r0 + h, j, c0 : c0 + w] = acc
                    acc = acc[by : by + bh, bx : bx + bw].copy()
                    r0, c0, h, w = r0 + by, c0 + bx, bh, bw
        count[r0 : r0 + h, j, c0 : c0 + w] = acc


def sat(mask: np.ndarray) -> np.ndarray:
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
    cameras, masks = undistorted(cameras, masks)
    nx, ny, nz = grid.shape
    vs = grid.voxel_size
    xs = grid.origin[0] + np.arange(nx + 1) * vs
    zs = grid.origin[2] + np.arange(nz + 1) * vs
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    count = np.zeros((nx, ny, nz), np.uint8)
    for cam, m in zip(cameras, masks):
        S = sat(m).astype(np.int64)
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
                count[:, j - 1, :] += footprint_hits(S, umin, umax, vmin, vmax, W, Hh).astype(np.uint8)
            prev = cur
    return count


def footprint_hits(S, umin, umax, vmin, vmax, W, H) -> np.ndarray:
    """Whether the pixel rectangle touched by ``[umin, umax] x [vmin, vmax]`` holds foreground.

    Pixel p covers [p - 0.5, p + 0.5): touched pixels are floor(x + 0.5), clipped to the
    image. A corner on the camera's centre plane (0 / 0, NaN) leaves the footprint
    unbounded: the whole image. ``S`` is the silhouette's summed-area table (``sat``).
    """
    with np.errstate(invalid="ignore"):
        bad = np.isnan(umin + umax + vmin + vmax)
    if bad.any():
        umin, umax, vmin, vmax = (
            np.where(bad, x, a) for x, a in ((-np.inf, umin), (np.inf, umax), (-np.inf, vmin), (np.inf, vmax))
        )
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

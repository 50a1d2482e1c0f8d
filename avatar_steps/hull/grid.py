"""The shared pieces of the visual hull: the voxel box, its planes and the views' masks.

``Grid`` (the box of voxels) and ``Hull`` (a carve's result); ``silhouette_box``, the box of
the silhouettes' frustums, and ``make_grid``, its voxels; ``plane_matrix``, a carving plane's
map to voxel centres; ``mask_bounds``, a silhouette's bounding rectangle; ``undistorted``,
the masks resampled to pinhole images for the carves.

Frames: world metres, +Y up. ``occupancy[i, j, k]`` is the voxel spanning
``origin + [i, j, k] * voxel_size`` to ``+ voxel_size``.
"""

from __future__ import annotations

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
def silhouette_box(
    cameras: list[Camera], masks: list[np.ndarray], margin_px: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (lo, hi) of the intersection of the silhouettes' frustums.

    Each view contributes the four half-spaces through its centre and the edges
    of the bounding rectangle of its silhouette (grown by ``margin_px``), and
    z_cam > 0; the box of that convex polytope comes from six linear programs.
    It contains every point that projects into all silhouettes. The programs (three variables,
    a few dozen constraints) go to OpenCV's simplex (``cv2.solveLP``), where SciPy's HiGHS costs
    a cold hull stage about 0.2 s to import and start; HiGHS takes the rare program that the
    simplex loses to rounding, and confirms a refusal. The boxes agree with HiGHS's on the rows
    scaled to metres within 1e-9 m (docs/performance.md).
    """
    import cv2

    A, b = frustum_rows(cameras, masks, margin_px)
    # solveLP maximises c . y over A y <= b, y >= 0: y = X + R, within a box of +-R metres.
    R = 100.0
    C = np.hstack([np.vstack([A, np.eye(3)]), np.concatenate([b + R * A.sum(axis=1), np.full(3, 2 * R)])[:, None]])
    eps = 1e-12 * float(np.abs(C).max())  # its tolerance, in the constraints' units
    lo, hi = np.zeros(3), np.zeros(3)
    for ax in range(3):
        for sign, out in ((-1.0, lo), (1.0, hi)):
            c = np.zeros(3)
            c[ax] = sign
            status, y = cv2.solveLP(c, C, eps)
            if status in (cv2.SOLVELP_SINGLE, cv2.SOLVELP_MULTI):
                out[ax] = float(np.ravel(y)[ax]) - R
            elif (x := _highs(-c, A, b, R)) is None:  # a refusal is confirmed by HiGHS
                raise ValueError("the silhouettes' frustums do not intersect: cameras and masks disagree")
            else:
                out[ax] = x[ax]
    return lo, hi


def frustum_rows(cameras: list[Camera], masks: list[np.ndarray], margin_px: float = 1.0):
    """(A (5 V, 3), b (5 V,)): the views' half-spaces ``A X <= b`` of :func:`silhouette_box`."""
    A, b = [], []
    for cam, m in zip(cameras, masks):
        x0, y0, x1, y1 = mask_bounds(m)
        if x1 < x0:
            raise ValueError(f"view {cam.id}: empty silhouette")
        u0, u1 = x0 - 0.5 - margin_px, x1 + 0.5 + margin_px
        v0, v1 = y0 - 0.5 - margin_px, y1 + 0.5 + margin_px
        P = cam.P
        # u >= u0  <=>  (P0 - u0 P2) . X >= 0 (for points in front); as rows of A X <= b.
        for row in (
            P[0] - u0 * P[2],
            u1 * P[2] - P[0],
            P[1] - v0 * P[2],
            v1 * P[2] - P[1],
            P[2] - 0.05 * np.array([0, 0, 0, 1.0]),
        ):
            A.append(-row[:3])
            b.append(row[3])
    return np.array(A), np.array(b)


def _highs(c, A, b, R):
    """SciPy's HiGHS on min c . X, A X <= b, |X| <= R: the solution, or None where infeasible."""
    from scipy.optimize import linprog

    res = linprog(c, A_ub=A, b_ub=b, bounds=[(-R, R)] * 3, method="highs")
    return res.x if res.status == 0 else None


def mask_bounds(m: np.ndarray) -> tuple[int, int, int, int]:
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
    return np.array([[0.0, vs, o[0] + 0.5 * vs], [0.0, 0.0, y], [vs, 0.0, o[2] + 0.5 * vs], [0.0, 0.0, 1.0]])


def undistorted(cameras, masks):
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

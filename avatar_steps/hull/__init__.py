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

The package: ``grid`` (the box, its planes and the masks, shared by the others),
``sweep`` (``carve_cpu``, ``carve_conservative``), ``octree`` (``carve_octree``), ``gl``
(``carve_gl``) and ``fill`` (``fill_holes``); this module holds the stage, ``visual_hull``,
and ``hull_mesh``, and re-exports the public names.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.cameras import Camera
from avatar_steps.hull.fill import fill_holes, fill_holes_inplace
from avatar_steps.hull.gl import carve_gl
from avatar_steps.hull.grid import Grid, Hull, make_grid, mask_bounds, plane_matrix, silhouette_box
from avatar_steps.hull.octree import carve_octree
from avatar_steps.hull.sweep import carve_conservative, carve_cpu

__all__ = [
    "Grid",
    "Hull",
    "carve_conservative",
    "carve_cpu",
    "carve_gl",
    "carve_octree",
    "fill_holes",
    "hull_mesh",
    "make_grid",
    "plane_matrix",
    "silhouette_box",
    "visual_hull",
]


# ---------------------------------------------------------------- the stage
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
            x0, y0, x1, y1 = mask_bounds(m)
            du, dv = max(x1 - x0, 1), max(y1 - y0, 1)
            if z[0] <= 0 or not (x0 - du <= uv[0, 0] <= x1 + du and y0 - dv <= uv[0, 1] <= y1 + dv):
                raise ValueError(
                    f"view {c.id}: the subject seen by the other views is not in front of this camera, "
                    "where its silhouette is (a wrong rotation or translation?)"
                )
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
        fill_holes_inplace(occ)  # occ is this call's own array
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

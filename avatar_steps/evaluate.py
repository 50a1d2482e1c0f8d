"""Evaluation against the ground truth of a synthetic set, measured with Open3D.

The truth is voxelised at the hull's own grid (a voxel is inside when its
centre is inside the true surface, Open3D's ray-casting occupancy), then the
hull is scored by IoU and by the share of true voxels it covers.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.hull import Grid


def voxelize_mesh(vertices: np.ndarray, faces: np.ndarray, grid: Grid) -> np.ndarray:
    """Occupancy (bool [nx, ny, nz]) of a closed mesh sampled at the grid's voxel centres."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    mesh = o3d.t.geometry.TriangleMesh(
        o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.int32))
    )
    scene.add_triangles(mesh)
    xs, ys, zs = (grid.centers(a) for a in range(3))
    P = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3).astype(np.float32)
    occ = scene.compute_occupancy(o3d.core.Tensor(P), nsamples=3).numpy()
    return occ.reshape(grid.shape) > 0.5


def hull_scores(hull: np.ndarray, truth: np.ndarray) -> dict:
    """``hull_iou`` and ``hull_gt_covered`` (share of true voxels inside the hull)."""
    inter = np.logical_and(hull, truth).sum()
    union = np.logical_or(hull, truth).sum()
    return {
        "hull_iou": float(inter / union) if union else 0.0,
        "hull_gt_covered": float(inter / truth.sum()) if truth.sum() else 0.0,
        "hull_voxels": int(hull.sum()),
        "gt_voxels": int(truth.sum()),
    }

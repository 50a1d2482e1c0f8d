"""Body-part division of the subject's silhouettes (paper section 3.2, figure 10).

The paper projects the boundary blobs found in the hull (armpits, crotch,
neck, elbows, knees, wrists) into the images and cuts each silhouette at the
body features they mark, into the same parts as the reference's images. Here
the hull itself carries those boundaries: each hull surface point takes the
body part of the nearest vertex of the aligned reference, whose part borders
sit at the skeleton's joints (the boundary blobs' positions); the labelled hull
is rendered from every camera, so each silhouette is cut along the projected
boundaries. Silhouette pixels the rendered hull misses take the part of the
nearest labelled pixel.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.render import MeshRenderer


def label_points(points: np.ndarray, ref_vertices: np.ndarray, ref_parts: np.ndarray) -> np.ndarray:
    """Part of the nearest reference vertex for each point (N, 3) -> (N,) int."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(ref_vertices).query(points, k=1)
    return ref_parts[idx]


def subject_part_maps(cameras, masks, hull_vertices, hull_faces, hull_parts) -> list:
    """Per view, an (H, W) int8 map: the body part of each silhouette pixel, -1 outside."""
    import cv2
    from scipy.ndimage import distance_transform_edt

    r = MeshRenderer(hull_vertices, hull_faces, labels=hull_parts)
    out = []
    for cam, m in zip(cameras, masks):
        lab = r.render(cam, shade=False, need=("label",)).label
        known = lab >= 0
        if not known.any():
            raise ValueError(f"view {cam.id}: the labelled hull does not project into the image")
        # Silhouette pixels outside the rendered hull: the nearest labelled pixel's part. Every
        # labelled pixel lies in the box of both, so the transform of the box is the image's.
        x, y, w, h = cv2.boundingRect((known | m).view(np.uint8))
        _, (ri, ci) = distance_transform_edt(~known[y : y + h, x : x + w], return_indices=True)
        part = np.full(m.shape, -1, np.int8)
        part[y : y + h, x : x + w] = np.where(m[y : y + h, x : x + w], lab[ri + y, ci + x], -1)
        out.append(part)
    r.release()
    return out

"""Colouring the avatar from the input images (per-vertex colour).

Per-vertex colour was chosen over a texture atlas: the avatar inherits the
reference's dense mesh (13 718 vertices, about 1 cm apart, near the input
images' pixel footprint at 256x512), and vertex colours travel through PLY and
glTF without a UV layout. For each view, a vertex is seen when it passes a
depth test against the avatar rendered from that camera and projects inside
the subject's silhouette; its colour there is the image's (bilinear). Views are
weighted by how squarely they see the surface (cosine of the normal with the
line of sight, squared) and by the vertex's distance from the silhouette's
edge (full weight ``edge_px`` pixels inside), so seams between views blend and
the mixed pixels of the contour count little. Vertices no view sees take their
neighbours' colour (harmonic interpolation over the mesh).
"""

from __future__ import annotations

import numpy as np

from avatar_steps.mapping import harmonic_fill
from avatar_steps.reference import silhouette_iou
from avatar_steps.render import MeshRenderer, vertex_normals


def vertex_colors(
    vertices, faces, cameras, images, masks, edge_px: float = 6.0, power: float = 2.0, depth_tol: float = 0.01
):
    """Per-vertex RGB (N, 3) uint8 and the number of views that coloured each vertex.

    ``images``: (H, W, 3) uint8 per camera; ``masks``: the subject's silhouettes.
    """
    import cv2

    n = len(vertices)
    normals = vertex_normals(vertices, faces)
    acc = np.zeros((n, 3))
    wsum = np.zeros(n)
    seen = np.zeros(n, int)
    r = MeshRenderer(vertices, faces)
    for cam, img, m in zip(cameras, images, masks):
        depth = r.render(cam, shade=False, need=("depth",)).depth
        uv, z = cam.project(vertices)
        p = np.floor(uv + 0.5).astype(int)
        ok = (p[:, 0] >= 0) & (p[:, 1] >= 0) & (p[:, 0] < cam.width) & (p[:, 1] < cam.height) & (z > 0)
        idx = np.nonzero(ok)[0]
        pi = p[idx]
        vis = (np.abs(depth[pi[:, 1], pi[:, 0]] - z[idx]) < depth_tol) & m[pi[:, 1], pi[:, 0]]
        idx, pi = idx[vis], pi[vis]
        sight = cam.center - vertices[idx]
        sight /= np.linalg.norm(sight, axis=1, keepdims=True)
        cos = np.clip(np.einsum("ij,ij->i", normals[idx], sight), 0, 1)
        inside = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 5)
        w = cos**power * np.clip(inside[pi[:, 1], pi[:, 0]] / edge_px, 0, 1)
        keep = w > 1e-6
        idx, w = idx[keep], w[keep]
        mx = uv[idx, 0].astype(np.float32).reshape(-1, 1)
        my = uv[idx, 1].astype(np.float32).reshape(-1, 1)
        col = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3)
        acc[idx] += w[:, None] * col
        wsum[idx] += w
        seen[idx] += 1
    r.release()
    have = wsum > 0
    rgb = np.zeros((n, 3))
    rgb[have] = acc[have] / wsum[have, None]
    rgb = harmonic_fill(faces, n, have, rgb)
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8), seen


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Peak signal-to-noise ratio (dB, peak 255) of two RGB images over ``mask``."""
    d = (a.astype(np.float64) - b.astype(np.float64))[mask]
    mse = float(np.mean(d**2)) if d.size else 0.0
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


def compare_views(vertices, faces, colors, cameras, images, plates, masks) -> list:
    """For each view: (PSNR over the union of both silhouettes, PSNR over the subject's pixels
    ``masks``, silhouette IoU) of the coloured avatar rendered over the plate against the image."""
    r = MeshRenderer(vertices, faces, colors)
    out = []
    for cam, img, plate, m in zip(cameras, images, plates, masks):
        g = r.render(cam, shade=False)
        comp = np.where(g.mask[..., None], g.rgb, plate)
        out.append((psnr(comp, img, g.mask | m), psnr(comp, img, m), silhouette_iou(g.mask, m)))
    r.release()
    return out

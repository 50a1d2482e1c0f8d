"""What an import does to a capture: masks from other tools, lens undistortion, the world frame.

- **Masks** (:func:`read_any_mask`): 0/255 or 0/1 grey, RGB(A) with the subject in its alpha
  channel, or a colour key (the background's colour, chroma-key style); thresholded to bool and
  checked against the view's size.
- **Undistortion** (:func:`undistort`): an image (bilinear) or a mask (nearest) resampled once with
  OpenCV to the distortion-free pinhole of the same K; pixels that no source pixel reaches are 0.
- **World frame** (:func:`up_from_cameras`, :func:`level`, :func:`floor_height`): the pipeline
  wants +Y up, metres and the floor at y = 0. The up direction is estimated from the cameras
  (the normal of the plane of a ring's centres, signed by the cameras' own image-up; or their mean
  image-up), the floor from the lowest point of the visual hull of the silhouettes.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.cameras import Camera
from avatar_steps.errors import require

KEY_TOLERANCE = 40  # colour-key distance (0..255 per channel, Euclidean) still taken as the key
AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}


# ---------------------------------------------------------------- masks
def read_any_mask(path, size, key=None) -> np.ndarray:
    """A mask file of another tool as (H, W) bool, the subject True.

    ``size`` (W, H) the view's; ``key`` an (R, G, B) background colour, or None: then an alpha
    channel that is not all opaque is the mask, else the grey level (max over the channels) with
    0/1 files told from 0/255 by their maximum (1: >= 1 is the subject; else >= 128)."""
    import cv2

    from avatar_steps import untrusted
    from avatar_steps.io import image_size

    w, h = image_size(path, "mask")
    require((w, h) == tuple(size), path, "mask", f"size {size[0]}x{size[1]} as its image (found {w}x{h})")
    with untrusted.quiet_codecs():
        m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    require(m is not None and m.shape[:2] == (h, w), path, "mask", "a decodable PNG or JPEG image")
    m = m.astype(np.float64) / (257.0 if m.dtype == np.uint16 else 1.0)
    if m.ndim == 3 and key is not None:
        bgr = np.asarray(key, float)[::-1]
        return np.linalg.norm(m[..., :3] - bgr, axis=2) > KEY_TOLERANCE
    if m.ndim == 3 and m.shape[2] == 4 and m[..., 3].min() < 255:
        return m[..., 3] >= 128
    grey = m.max(axis=2) if m.ndim == 3 else m
    return grey >= (1 if grey.max() <= 1 else 128)


# ---------------------------------------------------------------- undistortion
def has_distortion(cam: Camera) -> bool:
    return cam.dist is not None and bool(np.any(cam.dist))


def undistort(cam: Camera, image: np.ndarray, nearest: bool = False) -> np.ndarray:
    """``image`` (H, W[, C]) of ``cam`` resampled to the pinhole ``pinhole(cam)`` (the same K)."""
    import cv2

    d = np.asarray((list(cam.dist) + [0.0] * 5)[:5], float)
    mx, my = cv2.initUndistortRectifyMap(cam.K, d, None, cam.K, (cam.width, cam.height), cv2.CV_32FC1)
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.remap(image, mx, my, flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def distort(cam: Camera, image: np.ndarray, nearest: bool = False) -> np.ndarray:
    """The inverse: a pinhole image of ``cam``'s K as the lens ``cam.dist`` would see it (edges
    replicated). For tests and the worked example: synthetic distortion of a render."""
    import cv2

    d = np.asarray((list(cam.dist) + [0.0] * 5)[:5], float)
    v, u = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float64)
    pts = np.stack([u.ravel(), v.ravel()], axis=1)[:, None]
    und = cv2.undistortPoints(pts, cam.K, d, P=cam.K).reshape(cam.height, cam.width, 2).astype(np.float32)
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.remap(image, und[..., 0], und[..., 1], flags, borderMode=cv2.BORDER_REPLICATE)


def pinhole(cam: Camera) -> Camera:
    return Camera(cam.id, cam.width, cam.height, cam.K, cam.R, cam.t, None)


# ---------------------------------------------------------------- the world frame
def up_from_cameras(cams: list[Camera]) -> np.ndarray:
    """The up direction (unit, source frame) the cameras suggest: their mean image-up (-y axis);
    for cameras in a ring (centres spread in a plane), the plane's normal signed by it."""
    up = np.mean([-c.R[1] for c in cams], axis=0)
    up = up / max(np.linalg.norm(up), 1e-12)
    C = np.array([c.center for c in cams])
    if len(C) >= 3:
        s, V = np.linalg.svd(C - C.mean(0))[1:]
        # A ring: two spread directions, the third thin (under 20 % of the second).
        if s[1] > 1e-9 and s[2] < 0.2 * s[1]:
            n = V[2] / np.linalg.norm(V[2])
            return n if n @ up >= 0 else -n
    return up


def rotation_to_y(up) -> np.ndarray:
    """The smallest rotation Q with ``Q @ up = +Y``."""
    u = np.asarray(up, float) / np.linalg.norm(up)
    y = np.array([0.0, 1.0, 0.0])
    v, c = np.cross(u, y), float(u @ y)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * (1 / (1 + c))


def transform(cams: list[Camera], Q: np.ndarray, scale: float, offset) -> list[Camera]:
    """The cameras in the world ``X' = scale * Q @ X + offset`` (R' = R Q^T, t' = scale t - R' offset)."""
    out = []
    for c in cams:
        R = c.R @ Q.T
        t = scale * c.t - R @ np.asarray(offset, float)
        out.append(Camera(c.id, c.width, c.height, c.K, R, t, c.dist))
    return out


def floor_height(cams: list[Camera], masks: list[np.ndarray], resolution: int = 128) -> float | None:
    """The world y of the visual hull's lowest voxel centres (the soles), or None when none is carved."""
    from avatar_steps import criteria
    from avatar_steps.hull.grid import undistorted

    cams, masks = undistorted(cams, masks)
    h, _ = criteria.carve(cams, masks, resolution, 0)
    if h is None or not h.occupancy.any():
        return None
    j = int(np.nonzero(h.occupancy.any(axis=(0, 2)))[0].min())
    return float(h.grid.origin[1] + (j + 0.5) * h.grid.voxel_size)  # its lowest voxels' centres

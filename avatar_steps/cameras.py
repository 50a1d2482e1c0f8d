"""The one camera model of the project: OpenCV pinhole, world +Y up, metres.

``x_cam = R @ X_world + t``; x right, y down, z forward; ``[u, v, 1] ~ K @ x_cam``;
pixel (0, 0) is the centre of the top-left pixel (see docs/conventions.md). The
renderer, the hull and every later stage project through this module.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Camera:
    """A calibrated view.

    Attributes
    ----------
    id : str
        View id (letters, digits, ``_`` and ``-``).
    width, height : int
        Image size in pixels.
    K : (3, 3) float array
        Intrinsics in pixels, principal point in the pixel-centre convention.
    R : (3, 3) float array
        World-to-camera rotation (orthonormal, det +1).
    t : (3,) float array
        World-to-camera translation in metres.
    dist : (5,) float array or None
        OpenCV distortion (k1, k2, p1, p2, k3); None means none.
    """

    id: str
    width: int
    height: int
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    dist: np.ndarray | None = field(default=None)

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates (metres), ``-R^T t``."""
        return -self.R.T @ self.t

    @property
    def P(self) -> np.ndarray:
        """(3, 4) projection matrix ``K [R | t]``."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    def to_camera(self, X: np.ndarray) -> np.ndarray:
        """World points (..., 3) to camera coordinates (..., 3)."""
        return X @ self.R.T + self.t

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points (..., 3) to pixels.

        Returns
        -------
        uv : (..., 2) float array
            Pixel coordinates, (0, 0) the centre of the top-left pixel.
        z : (...,) float array
            Depth along the optical axis in metres (positive in front).
        """
        xc = self.to_camera(np.asarray(X, dtype=np.float64))
        z = xc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = xc[..., :2] / z[..., None]
        if self.dist is not None and np.any(self.dist):
            xn = _distort(xn, self.dist)
        uv = xn @ self.K[:2, :2].T + self.K[:2, 2]
        return uv, z

    def plane_homography(self, A: np.ndarray) -> np.ndarray:
        """Homography from plane coordinates to pixels.

        ``A`` is (4, 3): world point ``X = A @ [a, b, 1]`` homogeneous as
        ``[X, 1] = A4 @ [a, b, 1]``; the result maps ``[a, b, 1]`` to
        ``[u, v, 1]`` (up to scale). Used by the plane sweep (no distortion).
        """
        return self.P @ A

    def gl_projection(self, near: float = 0.05, far: float = 50.0) -> np.ndarray:
        """(4, 4) OpenGL clip matrix matching :meth:`project` (pixel centres at integers).

        Applied to camera coordinates with y down and z forward; the y row is
        negated so that OpenGL's bottom-up framebuffer, read back and flipped
        vertically, gives the image in OpenCV's row order.
        """
        fx, fy = self.K[0, 0], self.K[1, 1]
        cx, cy = self.K[0, 2], self.K[1, 2]
        s = self.K[0, 1]
        w, h = float(self.width), float(self.height)
        P = np.zeros((4, 4))
        P[0, 0] = 2 * fx / w
        P[0, 1] = 2 * s / w
        P[0, 2] = 2 * (cx + 0.5) / w - 1
        P[1, 1] = 2 * fy / h
        P[1, 2] = 2 * (cy + 0.5) / h - 1
        P[2, 2] = (far + near) / (far - near)
        P[2, 3] = -2 * far * near / (far - near)
        P[3, 2] = 1.0
        P[1, :] *= -1
        return P

    def gl_view(self) -> np.ndarray:
        """(4, 4) world-to-camera matrix ``[R t; 0 1]``."""
        M = np.eye(4)
        M[:3, :3] = self.R
        M[:3, 3] = self.t
        return M

    def with_size(self, width: int, height: int) -> Camera:
        """The same camera with an image scaled to ``width`` x ``height``."""
        sx, sy = width / self.width, height / self.height
        S = np.diag([sx, sy, 1.0])
        # Pixel centres at integers: u' + 0.5 = s (u + 0.5).
        S[0, 2] = 0.5 * (sx - 1)
        S[1, 2] = 0.5 * (sy - 1)
        return Camera(self.id, width, height, S @ self.K, self.R, self.t, self.dist)


def _distort(xn: np.ndarray, d: np.ndarray) -> np.ndarray:
    k1, k2, p1, p2, k3 = (list(d) + [0.0] * 5)[:5]
    x, y = xn[..., 0], xn[..., 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera ``(R, t)`` of a camera at ``eye`` looking at ``target``.

    Camera y points down in the image, so the world's up maps to -y.
    """
    eye = np.asarray(eye, float)
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))  # right = forward x up
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


def turntable_cameras(
    angles_deg,
    distance_m: float,
    camera_height_m: float,
    target_height_m: float,
    width: int,
    height: int,
    focal_px: float,
    principal_point=None,
    ids=None,
) -> list[Camera]:
    """Cameras on a circle around the vertical axis, all looking at the axis.

    Angle 0 puts the camera on +Z, in front of a subject facing +Z; angles
    grow counter-clockwise seen from above (towards +X).
    """
    if principal_point is None:
        principal_point = ((width - 1) / 2.0, (height - 1) / 2.0)
    K = np.array([[focal_px, 0, principal_point[0]], [0, focal_px, principal_point[1]], [0, 0, 1.0]])
    cams = []
    for i, a in enumerate(angles_deg):
        th = np.deg2rad(a)
        eye = np.array([distance_m * np.sin(th), camera_height_m, distance_m * np.cos(th)])
        target = np.array([0.0, target_height_m, 0.0])
        R, t = look_at(eye, target)
        vid = ids[i] if ids is not None else f"view_{i:02d}"
        cams.append(Camera(vid, int(width), int(height), K.copy(), R, t))
    return cams

"""The convention self-check: do the cameras agree with the silhouettes, and if not, which of
the usual convention mistakes explains it?

The visual hull of all views is carved and rendered back into every view; with cameras in the
right convention each silhouette is covered by the hull's outline (the mean IoU is near 1, short
of it by the voxels' sampling). The cameras are also read the
usual wrong ways; the one whose hull agrees well, and clearly better than as read, is named:

- ``c2w``: camera-to-world matrices read as world-to-camera (R, t replaced by R^T, -R^T t);
- ``gl``: OpenGL camera axes (y up, z backwards) read as OpenCV's (y, z flipped);
- ``transpose``: a rotation written transposed (R^T, t kept);
- ``degrees``: rotation vectors in degrees read as radians (EasyMocap's ``R_<id>``);
- ``pixel``: the principal point in the other pixel-centre convention (half a pixel off).

The half-pixel offset hardly changes a coarse hull: it is tested on its own, at a finer hull,
only when the agreement is otherwise good, and named only when it is clearly better.
Pure: cameras and masks in, a :class:`Finding` or None out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps.cameras import Camera
from avatar_steps.formats import GL_AXES

POOR_IOU = 0.8  # the mean hull-vs-silhouette IoU below which the cameras are doubted
FITS_IOU = 0.8  # a reading must agree at least this well to be named
BETTER_BY = 0.01  # ... and agree this much better than the cameras as read
CHECK_RESOLUTION = 64
PIXEL_RESOLUTION = 192
PIXEL_GAIN = 0.006  # the half-pixel reading must gain this much mean IoU to be named

MISTAKES = {
    "c2w": ("camera-to-world matrices read as world-to-camera", "--c2w"),
    "gl": ("OpenGL camera axes (y up, z backwards) read as OpenCV's (y down, z forward)", "--gl-axes"),
    "transpose": ("transposed rotation matrices", "--transpose"),
    "degrees": ("rotation vectors in degrees read as radians", "--degrees"),
    "pixel_corner": ("a corner-origin principal point (pixel centres at +0.5) read as centre-origin", "--pixel-corner"),
    "pixel_centre": ("a centre-origin principal point read as corner-origin (half a pixel off)", "--pixel-centre"),
}

REVERSED = {
    "c2w": "world-to-camera matrices read as camera-to-world",
    "gl": "OpenCV camera axes (y down, z forward) read as OpenGL's (y up, z backwards)",
}


@dataclass
class Finding:
    """What the self-check found: the ``code`` of a mistake (a key of MISTAKES, or ``poor`` when
    none explains the disagreement), the mean IoU as read and of the named reading."""

    code: str
    iou: float
    fixed_iou: float | None = None

    def message(self, context: str = "import", fmt: str | None = None) -> str:
        """The one line: ``cameras: looks like ...; re-run with --flag`` (``context`` "check":
        the flag of ``import``; ``fmt`` "nerfstudio": its file holds camera-to-world matrices in
        OpenGL axes, so those two mistakes are the other way round)."""
        if self.code == "poor":
            return (
                f"cameras: the hull of all views agrees poorly with the silhouettes (mean IoU {self.iou:.2f} < "
                f"{POOR_IOU}) and no usual convention mistake explains it"
            )
        what, flag = MISTAKES[self.code]
        if fmt == "nerfstudio" and self.code in REVERSED:
            what = REVERSED[self.code]
        again = "re-run with" if context == "import" else "re-import with"
        return (
            f"cameras: looks like {what}; {again} {flag} (hull agreement {self.iou:.2f}, read so {self.fixed_iou:.2f})"
        )


def fix(cams: list[Camera], code: str, rotvecs=None) -> list[Camera]:
    """The cameras read the other way ``code`` names (also how ``import`` applies its flags)."""
    import cv2

    out = []
    for i, c in enumerate(cams):
        K, R, t = c.K.copy(), c.R, c.t
        if code == "c2w":
            R, t = R.T, -R.T @ t
        elif code == "gl":
            R, t = GL_AXES @ R, GL_AXES @ t
        elif code == "transpose":
            R = R.T
        elif code == "degrees":
            R = cv2.Rodrigues(np.deg2rad(np.asarray(rotvecs[i], float)).reshape(3, 1))[0]
        elif code in ("pixel_corner", "pixel_centre"):
            K[:2, 2] += -0.5 if code == "pixel_corner" else 0.5
        else:
            raise ValueError(f"unknown reading {code!r}")
        out.append(Camera(c.id, c.width, c.height, K, R, t, c.dist))
    return out


def agreement(cams: list[Camera], masks: list[np.ndarray], resolution: int = CHECK_RESOLUTION) -> float:
    """Mean over the views of the IoU between the silhouette and the hull of all views rendered
    through the view's camera (0 when the views carve no hull)."""
    from avatar_steps import criteria
    from avatar_steps.hull.grid import undistorted
    from avatar_steps.reference import silhouette_iou

    cams, masks = undistorted(cams, masks)
    h, _ = criteria.carve(cams, masks, resolution, 0)
    if h is None or not h.occupancy.any():
        return 0.0
    sil = criteria.render(h, cams)
    return float(np.mean([silhouette_iou(s, m) for s, m in zip(sil, masks)]))


def self_check(cams: list[Camera], masks: list[np.ndarray], rotvecs=None, pixel: bool = True) -> Finding | None:
    """Check ``cams`` (this project's convention, as imported) against their silhouettes ``masks``
    ((H, W) bool). None when they agree; else the mistake that explains it, or ``poor``.

    ``rotvecs``: the rotation vectors as the file wrote them (EasyMocap), for the degrees reading.
    ``pixel``: also test the half-pixel offsets (a finer hull; costs a few carvings more).
    """
    masks = [np.asarray(m, bool) for m in masks]
    if len(cams) < 2:
        return None
    iou = agreement(cams, masks)
    codes = ["c2w", "gl", "transpose"] + (["degrees"] if rotvecs is not None else [])
    scores = {code: agreement(fix(cams, code, rotvecs), masks) for code in codes}
    best = max(scores, key=scores.get)
    # Relative, not only below a bar: a near-symmetric subject seen from mirrored views (a
    # transposed turntable rotation) still carves a hull that agrees fairly well.
    if scores[best] >= FITS_IOU and scores[best] > iou + BETTER_BY:
        return Finding(best, iou, scores[best])
    if iou < POOR_IOU:
        return Finding("poor", iou)
    if not pixel:
        return None
    fine = agreement(cams, masks, PIXEL_RESOLUTION)
    for code in ("pixel_corner", "pixel_centre"):
        other = agreement(fix(cams, code), masks, PIXEL_RESOLUTION)
        if other > fine + PIXEL_GAIN:
            return Finding(code, fine, other)
    return None

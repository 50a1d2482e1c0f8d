"""Silhouettes by thresholded background subtraction (the paper's section 3.1).

The difference between an image and the plate of its empty scene is measured
in CIELAB with the lightness down-weighted, so that shading and soft shadows
(which mostly change lightness) count less than a change of colour. The
thresholded difference is cleaned by a morphological opening and closing, small
holes are filled and only the largest connected component is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps.errors import InputError


@dataclass(frozen=True)
class SegmentParams:
    """Background subtraction settings.

    threshold : float
        Difference (CIELAB units, lightness weighted) above which a pixel is subject.
    lightness_weight : float
        Weight of the lightness difference, 0..1 (1 = plain Lab distance).
    open_px, close_px : int
        Radii of the opening (removes speckle) and closing (bridges gaps), pixels.
    hole_px : int
        Holes smaller than this many pixels are filled.
    keep_fraction : float
        Components at least this fraction of the largest are kept too (a body that the
        threshold cut in two at a belt of background-like colour).
    faint_threshold, faint_sigma : float
        The second, faint test (:func:`faint_difference`): where the difference averaged over a
        Gaussian window of ``faint_sigma`` pixels exceeds ``faint_threshold`` (Lab units), a pixel
        joined to the subject is subject too. 0 for either turns the test off. The threshold
        rises to ``faint_noise`` times the faint difference's 99th percentile over the background
        away from the subject (a plate that does not match the empty scene within noise: shadows,
        compression, a changed light), and the test is off where that reaches ``threshold``.
    """

    threshold: float = 12.0
    lightness_weight: float = 0.5
    open_px: int = 1
    close_px: int = 1
    hole_px: int = 300
    keep_fraction: float = 0.15
    faint_threshold: float = 3.0
    faint_sigma: float = 2.0
    faint_noise: float = 4.0


FAINT_AWAY_PX = 20  # background pixels this far from the subject measure the plate's own mismatch
FLOOR_BAND = 0.15  # the lowest share of the subject's height in a view, where shadows fall on the floor


def match_exposure(image: np.ndarray, plate: np.ndarray) -> np.ndarray:
    """The plate scaled by the image's exposure: the median ratio over the pixels where the two
    agree best (the background), so that a plate shot a little brighter or darker still fits."""
    # Every 4th pixel of every 4th row is plenty for a median, and 16 times cheaper.
    a = image[::4, ::4].astype(np.float32).mean(axis=2) + 1.0
    b = plate[::4, ::4].astype(np.float32).mean(axis=2) + 1.0
    r = (a / b).ravel()
    close = np.abs(np.log(r)) < np.quantile(np.abs(np.log(r)), 0.5)
    gain = float(np.median(r[close])) if close.any() else 1.0
    return np.clip(plate.astype(np.float32) * gain, 0, 255).astype(np.uint8)


def lab_difference(image: np.ndarray, plate: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32: image minus plate in OpenCV's 8-bit CIELAB (L in 0..255), made once per
    view for both tests."""
    import cv2

    return cv2.subtract(
        cv2.cvtColor(image, cv2.COLOR_RGB2LAB), cv2.cvtColor(plate, cv2.COLOR_RGB2LAB), dtype=cv2.CV_32F
    )


def _weigh_lightness(dl: np.ndarray, lightness_weight: float) -> None:
    """The L plane in Lab units (8-bit Lab stores 0..100 as 0..255), a darkening weighted down."""
    dl *= (100.0 / 255.0) * np.where(dl < 0, lightness_weight, 1.0)


def color_difference(lab: np.ndarray, lightness_weight: float = 0.5) -> np.ndarray:
    """Per-pixel difference (H, W) float32 of an image and its plate in weighted CIELAB, from
    their :func:`lab_difference`.

    Only a darkening is down-weighted by ``lightness_weight``: shading and shadows darken the
    background, they never brighten it, so a pixel brighter than its plate counts fully.
    """
    import cv2

    # Channel planes (contiguous: several times faster than strided channel arithmetic).
    dl, da, db = cv2.split(lab)
    _weigh_lightness(dl, lightness_weight)
    d2 = dl * dl
    d2 += da * da
    d2 += db * db
    return np.sqrt(d2, out=d2)


def faint_difference(lab: np.ndarray, strong: np.ndarray, sigma: float, lightness_weight=0.5):
    """The weighted Lab difference (H, W) float32 of an image and its plate (their
    :func:`lab_difference`), averaged as a vector over a Gaussian window of ``sigma`` pixels among
    the pixels that are not ``strong``.

    A light garment before a light plate differs from it by a few Lab units per pixel, no more
    than the sensor's noise; but its difference has one sign over the whole garment while the
    noise's averages away (by about ``1 / (2 sigma)``). Leaving the strongly different pixels out
    of the average keeps the subject's edges from bleeding into the background around it.
    """
    import cv2

    d = lab.copy()
    _weigh_lightness(d[..., 0], lightness_weight)
    w = (~strong).astype(np.float32)
    den = cv2.GaussianBlur(w, (0, 0), sigma)
    num = cv2.GaussianBlur(d * w[..., None], (0, 0), sigma)
    avg = num / np.maximum(den, 1e-3)[..., None]
    return np.sqrt(np.einsum("hwc,hwc->hw", avg, avg))


def segment(image: np.ndarray, plate: np.ndarray, params: SegmentParams = SegmentParams()) -> np.ndarray:
    """Silhouette (H, W) bool of the subject in ``image`` against its background ``plate``:
    the pixels that differ strongly from the plate, and those that differ faintly but
    consistently (:func:`faint_difference`) and touch them (hysteresis)."""
    import cv2

    plate = match_exposure(image, plate)
    lab = lab_difference(image, plate)
    d = color_difference(lab, params.lightness_weight)
    strong = d > params.threshold
    fg = strong.astype(np.uint8)
    if params.faint_threshold > 0 and params.faint_sigma > 0 and strong.any():
        # Darkening counts at the strong test's reduced weight (a light garment in shade is darker
        # than a light plate), but not near the floor, where a shadow darkens the plate and
        # nothing else: in the rows of the lowest FLOOR_BAND of the subject's height.
        faint = faint_difference(lab, strong, params.faint_sigma, params.lightness_weight)
        rows = np.flatnonzero(strong.any(axis=1))
        floor = int(rows[-1] - FLOOR_BAND * (rows[-1] - rows[0]))
        faint[floor:] = faint_difference(lab[floor:], strong[floor:], params.faint_sigma, 0.0)
        cand = _touching(strong, faint > params.faint_threshold)

        # The background's own faint level: away from the strong pixels and from the candidate
        # (and its blurred rim). A plate that matches the empty scene only to more than noise
        # raises the threshold, or turns the test off.
        def grow(m, r):
            return cv2.dilate(m.astype(np.uint8), np.ones((2 * r + 1,) * 2, np.uint8)) > 0

        away = ~grow(strong, FAINT_AWAY_PX) & ~grow(cand, int(np.ceil(3 * params.faint_sigma)))
        level = float(np.percentile(faint[away], 99)) if away.sum() >= 1000 else np.inf
        t = max(params.faint_threshold, params.faint_noise * level)
        if t < params.threshold:
            fg = _touching(strong, faint > t).astype(np.uint8)
    if params.open_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * params.open_px + 1,) * 2)
        fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, k)
    if params.close_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * params.close_px + 1,) * 2)
        fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, k)
    return clean_mask(fg.astype(bool), params.hole_px, params.keep_fraction)


def _touching(seeds: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """``seeds`` and the 8-connected components of ``seeds | cand`` that contain a seed."""
    import cv2

    n, lab = cv2.connectedComponents((seeds | cand).astype(np.uint8), connectivity=8)
    touched = np.zeros(n, bool)
    touched[np.unique(lab[seeds])] = True
    touched[0] = False
    return touched[lab]


def clean_mask(mask: np.ndarray, hole_px: int = 300, keep_fraction: float = 0.15) -> np.ndarray:
    """Keep the largest 8-connected component (and those at least ``keep_fraction`` of it);
    fill holes under ``hole_px`` pixels."""
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(mask.shape, bool)
    areas = stats[:, cv2.CC_STAT_AREA]
    keep = areas >= keep_fraction * areas[1:].max()
    keep[0] = False  # label 0: the background
    out = keep[lab]
    if hole_px > 0:
        # scikit-image's remove_small_holes (4-connected background pieces of at most hole_px
        # pixels, border or not), by OpenCV: importing skimage.morphology costs 0.1 to 0.5 s.
        _, lab, stats, _ = cv2.connectedComponentsWithStats((~out).astype(np.uint8), connectivity=4)
        small = stats[:, cv2.CC_STAT_AREA] <= hole_px
        small[0] = False  # label 0: the silhouette itself
        out = out | small[lab]
    return out


# A forearm is about 5 % of the body's height across; when the subject is too short in the
# images the silhouettes merge the arms with the torso, and the skeleton that comes out can face
# backwards with left and right swapped while looking complete. The subject's median height over the views (pixels) below which the pose stage cannot separate
# the limbs: 80 px puts a forearm (about 5 % of the height) at 4 px across.
MIN_SUBJECT_PX = 80


def subject_heights_px(masks) -> list:
    """Per view, the height (pixels) of the silhouette's bounding box (0 for an empty one)."""
    out = []
    for m in masks:
        rows = np.flatnonzero(np.asarray(m).any(axis=1))
        out.append(int(rows[-1] - rows[0] + 1) if rows.size else 0)
    return out


def require_subject_size(cams, masks, where="(silhouettes)") -> None:
    """Refuse views whose subject is too small for the pose stage (median height, pixels)."""
    heights = subject_heights_px(masks)
    median = float(np.median(heights)) if heights else 0.0
    if median < MIN_SUBJECT_PX:
        small = min(range(len(heights)), key=heights.__getitem__)
        raise InputError(
            where,
            "subject_height_px",
            f"a subject at least {MIN_SUBJECT_PX} px tall in the images (median {median:.0f} px over "
            f"{len(heights)} views, {heights[small]} px in view '{cams[small].id}'): move the cameras closer "
            "or use larger images",
        )

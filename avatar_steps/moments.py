"""Image moments of 2D blobs (the paper's equations 1 to 4, after Hu).

For a blob g(x, y) on a pixel grid (x the column, y the row):

* raw moments ``m_pq = sum x^p y^q g`` and central moments
  ``mu_pq = sum (x - xbar)^p (y - ybar)^q g`` (eq. 1);
* area ``m00`` (eq. 2) and centroid ``(m10 / m00, m01 / m00)`` (eq. 3);
* orientation ``phi = 1/2 atan2(2 mu11, mu20 - mu02)`` (radians, from the x axis
  towards y) and the semi-axes ``alpha``, ``beta`` of the ellipse with the
  same second moments (eq. 4); eccentricity ``sqrt(1 - beta^2 / alpha^2)``.

:func:`blob_moments` evaluates the equations directly on one blob;
:func:`label_moments` is the fast path of the paper's reference 15: the
moments of every blob of a labelled image (or of every slice of a labelled
volume) at once, from one pass of weighted bincounts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BlobMoments:
    """Moments of one blob, in pixel units of the image it came from."""

    area: float
    centroid: tuple  # (xbar, ybar): column, row
    mu20: float
    mu11: float
    mu02: float
    phi: float
    alpha: float
    beta: float
    eccentricity: float


def raw_moment(g: np.ndarray, p: int, q: int) -> float:
    """``m_pq`` of an image g (rows = y, columns = x), equation 1."""
    y, x = np.indices(g.shape, dtype=np.float64)
    return float(np.sum(x**p * y**q * g))


def central_moment(g: np.ndarray, p: int, q: int) -> float:
    """``mu_pq`` of an image g about its centroid, equation 1."""
    m00 = raw_moment(g, 0, 0)
    xb, yb = raw_moment(g, 1, 0) / m00, raw_moment(g, 0, 1) / m00
    y, x = np.indices(g.shape, dtype=np.float64)
    return float(np.sum((x - xb) ** p * (y - yb) ** q * g))


def ellipse(m00, mu20, mu11, mu02):
    """Orientation phi, semi-axes alpha >= beta and eccentricity from second moments (eq. 4).

    Works on scalars or arrays. ``atan2`` keeps phi right when ``mu20 == mu02``.
    """
    m00, mu20, mu11, mu02 = (np.asarray(a, np.float64) for a in (m00, mu20, mu11, mu02))
    phi = 0.5 * np.arctan2(2 * mu11, mu20 - mu02)
    root = np.sqrt((mu20 - mu02) ** 2 + 4 * mu11**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.sqrt(np.maximum(2 * (mu20 + mu02 + root) / m00, 0))
        beta = np.sqrt(np.maximum(2 * (mu20 + mu02 - root) / m00, 0))
        ecc = np.where(alpha > 0, np.sqrt(np.clip(1 - (beta / np.where(alpha > 0, alpha, 1)) ** 2, 0, 1)), 0.0)
    return phi, alpha, beta, ecc


def blob_moments(g: np.ndarray) -> BlobMoments:
    """Moments of the blob ``g`` (bool or intensity image) straight from equations 1 to 4."""
    g = np.asarray(g, np.float64)
    m00 = raw_moment(g, 0, 0)
    if m00 <= 0:
        raise ValueError("empty blob: m00 = 0")
    xb, yb = raw_moment(g, 1, 0) / m00, raw_moment(g, 0, 1) / m00
    mu20, mu11, mu02 = central_moment(g, 2, 0), central_moment(g, 1, 1), central_moment(g, 0, 2)
    phi, a, b, e = ellipse(m00, mu20, mu11, mu02)
    return BlobMoments(m00, (xb, yb), mu20, mu11, mu02, float(phi), float(a), float(b), float(e))


def moments_of_points(labels: np.ndarray, x: np.ndarray, y: np.ndarray, n: int, weights=None) -> dict:
    """Moments of every blob at once from its points' coordinates (the fast path).

    Parameters
    ----------
    labels : (P,) int, the blob (1..n) of each point; points of label 0 are ignored.
    x, y : (P,) float, the point coordinates (pixels, or metres for hull slices).
    n : number of blobs.
    weights : (P,) float, g(x, y) of each point (1 by default).

    Returns
    -------
    dict of (n,) arrays: ``area`` (sum of g), ``cx``, ``cy``, ``mu20``, ``mu11``,
    ``mu02``, ``phi``, ``alpha``, ``beta``, ``eccentricity``. Second moments are
    accumulated about the centroid, so they stay exact far from the origin.
    """
    lab = np.asarray(labels).ravel()
    x = np.asarray(x, np.float64).ravel()
    y = np.asarray(y, np.float64).ravel()
    g = np.ones_like(x) if weights is None else np.asarray(weights, np.float64).ravel()
    keep = lab > 0
    lab, x, y, g = lab[keep], x[keep], y[keep], g[keep]
    m00 = np.bincount(lab, g, n + 1)[1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        cx = np.bincount(lab, g * x, n + 1)[1:] / m00
        cy = np.bincount(lab, g * y, n + 1)[1:] / m00
    dx = x - cx[lab - 1]
    dy = y - cy[lab - 1]
    mu20 = np.bincount(lab, g * dx * dx, n + 1)[1:]
    mu11 = np.bincount(lab, g * dx * dy, n + 1)[1:]
    mu02 = np.bincount(lab, g * dy * dy, n + 1)[1:]
    phi, a, b, e = ellipse(m00, mu20, mu11, mu02)
    return {
        "area": m00,
        "cx": cx,
        "cy": cy,
        "mu20": mu20,
        "mu11": mu11,
        "mu02": mu02,
        "phi": phi,
        "alpha": a,
        "beta": b,
        "eccentricity": e,
    }


def label_moments(labels: np.ndarray, n: int | None = None) -> dict:
    """Moments of every blob of a labelled image (0 = background), all at once.

    ``labels`` is (H, W) int; blob k > 0 is where ``labels == k``. Returns the
    arrays of :func:`moments_of_points` indexed by label - 1, in pixel units
    (``cx`` the column, ``cy`` the row).
    """
    labels = np.asarray(labels)
    if n is None:
        n = int(labels.max()) if labels.size else 0
    y, x = np.indices(labels.shape, dtype=np.float64)
    return moments_of_points(labels, x, y, n)


def cv2_moments(mask: np.ndarray) -> BlobMoments:
    """The same moments through OpenCV's ``cv2.moments`` (binary image)."""
    import cv2

    m = cv2.moments(np.ascontiguousarray(mask, np.uint8), binaryImage=True)
    if m["m00"] <= 0:
        raise ValueError("empty blob: m00 = 0")
    phi, a, b, e = ellipse(m["m00"], m["mu20"], m["mu11"], m["mu02"])
    return BlobMoments(
        m["m00"],
        (m["m10"] / m["m00"], m["m01"] / m["m00"]),
        m["mu20"],
        m["mu11"],
        m["mu02"],
        float(phi),
        float(a),
        float(b),
        float(e),
    )

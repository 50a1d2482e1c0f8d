"""Moments: the fast paths against the paper's equations and against scikit-image."""

import numpy as np
import pytest
from skimage.measure import regionprops

from avatar_steps import moments


def _random_blob(rng, shape=(64, 96)):
    """A random blob: a rotated ellipse with a random rectangle cut out or added."""
    yy, xx = np.indices(shape)
    cx, cy = rng.uniform(25, shape[1] - 25), rng.uniform(20, shape[0] - 20)
    a, b, th = rng.uniform(5, 18), rng.uniform(2, 12), rng.uniform(0, np.pi)
    u = (xx - cx) * np.cos(th) + (yy - cy) * np.sin(th)
    v = -(xx - cx) * np.sin(th) + (yy - cy) * np.cos(th)
    m = (u / a) ** 2 + (v / b) ** 2 <= 1
    r0, c0 = int(cy), int(cx)
    m[r0 : r0 + rng.integers(1, 6), c0 : c0 + rng.integers(1, 8)] = rng.random() < 0.5
    return m


def _rel(a, b):
    return abs(a - b) / max(abs(b), 1e-12)


@pytest.mark.parametrize("seed", range(20))
def test_fast_paths_match_the_equations(seed):
    m = _random_blob(np.random.default_rng(seed))
    d = moments.blob_moments(m)
    fast = moments.label_moments(m.astype(int))
    cv = moments.cv2_moments(m)
    for name in ("area", "mu20", "mu11", "mu02", "alpha", "beta", "eccentricity"):
        assert _rel(fast[name][0], getattr(d, name)) < 1e-9, name
        assert _rel(getattr(cv, name), getattr(d, name)) < 1e-9, name
    assert _rel(fast["cx"][0], d.centroid[0]) < 1e-9 and _rel(fast["cy"][0], d.centroid[1]) < 1e-9
    assert abs(np.angle(np.exp(2j * (fast["phi"][0] - d.phi)))) < 1e-9


@pytest.mark.parametrize("seed", range(20))
def test_match_regionprops(seed):
    m = _random_blob(np.random.default_rng(100 + seed))
    d = moments.blob_moments(m)
    r = regionprops(m.astype(np.uint8))[0]
    assert d.area == r.area
    np.testing.assert_allclose(d.centroid, (r.centroid[1], r.centroid[0]), rtol=1e-6)
    assert _rel(d.alpha, r.axis_major_length / 2) < 1e-6
    assert _rel(d.beta, r.axis_minor_length / 2) < 1e-6
    assert abs(d.eccentricity - r.eccentricity) < 1e-6
    # regionprops measures from the row axis; phi from the column (x) axis towards the rows.
    assert abs(np.angle(np.exp(2j * (d.phi - (np.pi / 2 - r.orientation))))) < 1e-6


def test_many_blobs_at_once():
    rng = np.random.default_rng(7)
    lab = np.zeros((80, 200), int)
    masks = []
    for k in range(4):
        m = np.zeros_like(lab, bool)
        m[:, 50 * k : 50 * k + 50] = _random_blob(rng, (80, 50))
        lab[m] = k + 1
        masks.append(m)
    fast = moments.label_moments(lab, 4)
    for k, m in enumerate(masks):
        d = moments.blob_moments(m)
        assert _rel(fast["alpha"][k], d.alpha) < 1e-9
        assert _rel(fast["cx"][k], d.centroid[0]) < 1e-9


def test_circle_and_segment_invariants():
    yy, xx = np.indices((101, 101))
    disc = (xx - 50) ** 2 + (yy - 50) ** 2 <= 30**2
    d = moments.blob_moments(disc)
    assert d.eccentricity < 0.02 and abs(d.alpha - 30) < 0.5 and abs(d.beta - 30) < 0.5
    bar = np.zeros((20, 101), bool)
    bar[10, :] = True
    b = moments.blob_moments(bar)
    assert abs(b.phi) < 1e-12 and b.beta == 0 and b.eccentricity == 1.0

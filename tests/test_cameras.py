"""The renderer's and the hull's cameras are one model, with no half-pixel shift."""

import cv2
import numpy as np
import pytest

from avatar_steps import synthetic
from avatar_steps.cameras import Camera, look_at, turntable_cameras
from avatar_steps.render import MeshRenderer


def _in_silhouette_share(cams, masks, vertices):
    shares = []
    for c, m in zip(cams, masks):
        uv, z = c.project(vertices)
        p = np.floor(uv + 0.5).astype(int)
        inside = (p[:, 0] >= 0) & (p[:, 1] >= 0) & (p[:, 0] < c.width) & (p[:, 1] < c.height) & (z > 0)
        near = cv2.dilate(m.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        shares.append(near[p[inside, 1], p[inside, 0]].mean())
    return np.array(shares)


def test_truth_vertices_project_into_rendered_silhouettes(wolf_views, wolf_mesh):
    cams, _, truth = wolf_views
    shares = _in_silhouette_share(cams, truth, wolf_mesh[0])
    assert shares.min() >= 0.995, shares


def test_off_centre_principal_point(wolf_spec_dict):
    d = dict(wolf_spec_dict)
    d["cameras"] = dict(d["cameras"], count=3, principal_point=[100.0, 300.0])
    spec = synthetic.parse_spec(d, "off_centre.yaml")
    ds = synthetic.render_spec(spec)
    shares = _in_silhouette_share(ds.cameras, ds.masks, ds.body.vertices)
    assert shares.min() >= 0.995, shares


@pytest.mark.parametrize("pp", [(63.5, 31.5), (20.25, 50.75)])
def test_no_half_pixel_shift(pp):
    """A square whose image spans u in [10.3, 20.7] lights exactly the pixel centres 11..20."""
    f, dist = 100.0, 2.0
    K = np.array([[f, 0, pp[0]], [0, f, pp[1]], [0, 0, 1.0]])
    cam = Camera("c", 128, 64, K, np.eye(3), np.zeros(3))
    # Back-project the wanted pixel rectangle onto the plane z = dist.
    u0, u1, v0, v1 = 10.3, 20.7, 5.2, 9.6
    x = lambda u: (u - pp[0]) / f * dist  # noqa: E731
    y = lambda v: (v - pp[1]) / f * dist  # noqa: E731
    V = np.array([[x(u0), y(v0), dist], [x(u1), y(v0), dist], [x(u1), y(v1), dist], [x(u0), y(v1), dist]])
    F = np.array([[0, 1, 2], [0, 2, 3]])
    m = MeshRenderer(V, F).render(cam).mask
    cols = np.nonzero(m.any(axis=0))[0]
    rows = np.nonzero(m.any(axis=1))[0]
    assert (cols.min(), cols.max()) == (11, 20)
    assert (rows.min(), rows.max()) == (6, 9)
    uv, _ = cam.project(V)
    np.testing.assert_allclose(uv[:, 0], [u0, u1, u1, u0], atol=1e-9)


def test_gl_matrix_matches_projection():
    cams = turntable_cameras([0, 70, 200], 3.0, 1.2, 0.9, 200, 300, 400.0, principal_point=(90.0, 160.0))
    X = np.random.default_rng(0).uniform([-0.5, 0, -0.5], [0.5, 1.8, 0.5], (50, 3))
    for c in cams:
        uv, z = c.project(X)
        clip = (c.gl_projection() @ c.gl_view() @ np.c_[X, np.ones(len(X))].T).T
        ndc = clip[:, :2] / clip[:, 3:]
        # GL window x = (ndc + 1) / 2 * w with pixel centres at +0.5; the read-back is flipped
        # vertically, so image row v = h - window y.
        u = (ndc[:, 0] + 1) / 2 * c.width - 0.5
        v = (1 - ndc[:, 1]) / 2 * c.height - 0.5
        np.testing.assert_allclose(u, uv[:, 0], atol=1e-6)
        np.testing.assert_allclose(v, uv[:, 1], atol=1e-6)


def test_look_at_is_a_proper_rotation_with_y_down():
    R, t = look_at([0, 1.0, 3.0], [0, 1.0, 0])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # World up projects upward in the image (smaller v); world +X (subject's left) to the image right.
    c = Camera("c", 100, 100, np.array([[100.0, 0, 50], [0, 100, 50], [0, 0, 1]]), R, t)
    uv, _ = c.project(np.array([[0, 1.0, 0], [0, 1.5, 0], [0.5, 1.0, 0]]))
    assert uv[1, 1] < uv[0, 1]
    assert uv[2, 0] > uv[0, 0]

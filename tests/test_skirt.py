"""The fit method's skirt layer (avatar_steps.skirt): its geometry, on arrays."""

import numpy as np

from avatar_steps import skirt
from avatar_steps.cameras import turntable_cameras
from avatar_steps.export import JOINT_ORDER


def test_corner_cutting_touches_each_side_at_its_middle():
    """The curve of a square keeps inside it, touches the middle of every side, tangent, and
    cuts the corners (the B-spline of a unit square passes sqrt(2) / 8 from a corner)."""
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    c = skirt.corner_cut(sq, rounds=6)
    assert c.min() >= 0 and c.max() <= 1
    for mid, axis in (([0.5, 0], 1), ([1, 0.5], 0), ([0.5, 1], 1), ([0, 0.5], 0)):
        near = np.linalg.norm(c - mid, axis=1) < 0.01
        assert near.sum() >= 2 and np.abs(c[near, axis] - mid[axis]).max() < 1e-3
    corner = np.linalg.norm(c, axis=1).min()
    assert 0.176 < corner < 0.178, corner  # the quadratic Bezier at a corner: (1/8, 1/8)


def test_radii_of_a_circle():
    a = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    curve = np.c_[0.3 + 0.2 * np.cos(a), -0.1 + 0.2 * np.sin(a)]
    r = skirt.radii(curve, np.array([0.3, -0.1]), 32)
    assert np.allclose(r, 0.2, atol=1e-4)


def test_tube_faces_close_each_ring():
    F = skirt.tube_faces(3, 8)
    assert F.shape == (2 * 8 * 2, 3) and F.max() == 3 * 8 - 1
    edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    # An open tube: every edge between two triangles but those of the first and last rings.
    assert (count == 2).sum() == len(count) - 2 * 8 and set(count) == {1, 2}


def _legs(apart: float) -> dict:
    j = {n: np.zeros(3) for n in JOINT_ORDER}
    for side, x in (("l", apart), ("r", -apart)):
        j[f"{side}_hip"], j[f"{side}_knee"], j[f"{side}_ankle"] = (
            np.array([x, 0.9, 0]),
            np.array([x, 0.5, 0]),
            np.array([x, 0.1, 0]),
        )
    return j


def _cams():
    return turntable_cameras(np.arange(8) * 45.0, 3.0, 0.7, 0.6, 300, 400, 500.0)


def _cylinder(r, x, lo, hi, sections=48):
    """A closed vertical cylinder (axis Y) as (vertices, faces), its triangles under 2 cm."""
    import trimesh

    c = trimesh.creation.cylinder(radius=r, height=hi - lo, sections=sections)
    c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    c.apply_translation([x, (lo + hi) / 2, 0])
    return trimesh.remesh.subdivide_to_size(c.vertices, c.faces, 0.02)


def test_cross_section_of_a_cylinder_after_corner_cutting():
    """8 views of a 15 cm cylinder: the hull's section is an octagon standing off by up to
    8 % at its corners; the corner-cut curve keeps within 3 mm of the circle."""
    from avatar_steps import reference

    cams = _cams()
    masks = reference.silhouettes(*_cylinder(0.15, 0.0, 0.3, 0.9, 256), cams)
    c = np.array([0.0, 0.6, 0.0])
    poly = skirt.cross_section(cams, masks, 0.6, c)
    r_poly = skirt.radii(poly, c[[0, 2]], 256)
    r = skirt.radii(skirt.corner_cut(poly), c[[0, 2]], 256)
    assert np.abs(r - 0.15).max() < 0.003, np.abs(r - 0.15).max()
    assert np.abs(r - 0.15).mean() < np.abs(r_poly - 0.15).mean()
    assert skirt.cross_section(cams, masks, 0.6, np.array([0.4, 0.6, 0.0])) is None


def test_layer_weights_follow_the_nearer_hip():
    j = _legs(0.1)
    names = list(JOINT_ORDER)
    layer = np.array([[0.12, 0.5, 0.1], [-0.12, 0.5, 0.1], [0.0, 0.5, 0.15], [0.0, 0.85, 0.15]])
    body = np.array([[0.0, 0.9, 0.1]])
    bj = np.array([[names.index("sacroiliac"), 0, 0, 0]], np.uint16)
    bw = np.array([[1.0, 0, 0, 0]], np.float32)
    jn, w = skirt.layer_weights(layer, body, bj, bw, j, names)
    W = np.zeros((len(layer), len(names)))
    np.add.at(W, (np.repeat(np.arange(len(layer)), 4), jn.astype(int).ravel()), w.ravel())
    li, ri, si = names.index("l_hip"), names.index("r_hip"), names.index("sacroiliac")
    assert W[0, li] == 1 and W[1, ri] == 1  # beyond a leg's axis: that leg alone
    assert abs(W[2, li] - 0.5) < 1e-6 and abs(W[2, ri] - 0.5) < 1e-6  # between them: half each
    assert W[3, si] == 1  # at the top: the body's own weights
    assert np.allclose(w.sum(axis=1), 1)


def _mesh(*parts):
    import trimesh

    m = trimesh.util.concatenate(parts)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def _body_and_skirt():
    """A body of two 6 cm legs 20 cm apart under a pelvis (its crotch at 0.85 m), and a
    20 cm skirt around them from 1.0 m down to 0.45 m."""
    import trimesh

    box = trimesh.creation.box([0.3, 0.25, 0.2])
    box.apply_translation([0, 0.975, 0])
    pelvis = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(box.vertices, box.faces, 0.02))
    legs = [trimesh.Trimesh(*_cylinder(0.06, x, 0.05, 0.87)) for x in (0.1, -0.1)]
    body = _mesh(pelvis, *legs)
    garment = _mesh(pelvis, *legs, trimesh.Trimesh(*_cylinder(0.2, 0.0, 0.45, 1.0, 96)))
    return body, garment


def test_the_legs_are_bridged_by_a_skirt_and_not_by_trousers():
    from avatar_steps import reference

    (BV, BF), (GV, GF) = _body_and_skirt()
    j = _legs(0.1)
    cams = _cams()
    bare = reference.silhouettes(BV, BF, cams)
    clothed = reference.silhouettes(GV, GF, cams)
    assert skirt.bridged_span(BV, j, cams, bare) is None
    crotch, hem = skirt.bridged_span(BV, j, cams, clothed)
    # The hem seen from above its height: the hull reaches a little below it.
    assert abs(crotch - 0.85) < 0.01 and 0.425 < hem < 0.45, (crotch, hem)
    layer = skirt.skirt_layer(BV, BV, j, cams, clothed)
    X = layer.vertices
    r = np.hypot(X[:, 0], X[:, 2])[X[:, 1] > 0.47]  # below the hem the hull is the skirt's cone
    assert np.abs(r - 0.2).max() < 0.006, np.abs(r - 0.2).max()
    # The legs inside the skirt are hidden, the pelvis above it and the legs below are not.
    y = BV[:, 1]
    legs_in = (y > 0.5) & (y < 0.84) & (np.abs(BV[:, 0]) > 0.03)
    assert layer.hidden[legs_in].mean() > 0.95 and not layer.hidden[(y < 0.4) | (y > 0.9)].any()
    # Labelled parts: only the torso's and the legs' vertices are hidden (a hand against a
    # skirt stays).
    from avatar_steps.body import PARTS

    parts = np.full(len(BV), PARTS.index("l_thigh"))
    parts[BV[:, 0] < 0] = PARTS.index("l_hand")
    labelled = skirt.skirt_layer(BV, BV, j, cams, clothed, parts)
    assert not labelled.hidden[BV[:, 0] < 0].any()
    assert np.array_equal(labelled.hidden[BV[:, 0] >= 0], layer.hidden[BV[:, 0] >= 0])
    V, F = skirt.with_layer(BV, BF, layer)
    assert len(V) == len(BV) + len(layer.vertices) and F.max() == len(V) - 1


def test_view_axes():
    """Opposite views share an axis: a ring of 4 gives 2, of 6 gives 3, of 8 gives 4; 4 views
    over half a turn give 4. The layer wants 3 (skirt.AXES)."""
    for angles, axes in ((np.arange(4) * 90.0, 2), (np.arange(6) * 60.0, 3), (np.arange(8) * 45.0, 4)):
        cams = turntable_cameras(angles, 3.0, 1.0, 1.0, 100, 100, 100.0)
        assert skirt.view_axes(cams, np.zeros(3)) == axes, angles
    assert skirt.view_axes(turntable_cameras([0, 45, 90, 135], 3.0, 1.0, 1.0, 100, 100, 100.0), np.zeros(3)) == 4
    assert skirt.view_axes(turntable_cameras([0, 10, 190], 3.0, 1.0, 1.0, 100, 100, 100.0), np.zeros(3)) == 1

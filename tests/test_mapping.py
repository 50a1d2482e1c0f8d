"""The paper's 2D mapping on its own, the unprojection, and the reshaped avatar on the synthetic sets."""

import numpy as np
import pytest
from conftest import POSES

from avatar_steps import body, divide, evaluate, hull, mapping, reference
from avatar_steps.cameras import Camera


def _rect(h, w, r0, r1, c0, c1):
    m = np.zeros((h, w), bool)
    m[r0 : r1 + 1, c0 : c1 + 1] = True
    return m


def test_rectangle_scaled_anisotropically():
    ref = mapping.part_extent(_rect(100, 100, 10, 29, 20, 39))  # 20 rows x 20 cols
    sub = mapping.part_extent(_rect(100, 100, 40, 99, 5, 14))  # 60 rows x 10 cols
    # Part limits (outer pixel edges) onto part limits, exactly.
    corners = np.array([[19.5, 9.5], [39.5, 9.5], [19.5, 29.5], [39.5, 29.5]])
    np.testing.assert_allclose(
        mapping.map_points(corners, ref, sub), [[4.5, 39.5], [14.5, 39.5], [4.5, 99.5], [14.5, 99.5]], atol=1e-12
    )
    # The middle onto the middle; scales 3 in v and 0.5 in u.
    np.testing.assert_allclose(mapping.map_points(np.array([[29.5, 19.5]]), ref, sub), [[9.5, 69.5]], atol=1e-12)


def test_trapezoid_rows_map_onto_rows():
    h, w = 60, 80
    ref = np.zeros((h, w), bool)
    sub = np.zeros((h, w), bool)
    for r in range(10, 50):
        ref[r, 30 - (r - 10) // 4 : 50 + (r - 10) // 4] = True  # widening downwards
        sub[r, 20 : 40 + (r - 10) // 2] = True  # right side slanted
    e_r, e_s = mapping.part_extent(ref), mapping.part_extent(sub)
    for r in (10, 25, 49):
        lo, hi = np.nonzero(ref[r])[0][[0, -1]]
        slo, shi = np.nonzero(sub[r])[0][[0, -1]]
        out = mapping.map_points(np.array([[lo - 0.5, r], [hi + 0.5, r]], float), e_r, e_s)
        np.testing.assert_allclose(out[:, 0], [slo - 0.5, shi + 0.5], atol=1e-9)
        np.testing.assert_allclose(out[:, 1], [r, r], atol=1e-9)  # same v-range: rows stay


def test_unprojection_keeps_depth():
    K = np.array([[500.0, 0, 120.3], [0, 510, 250.7], [0, 0, 1]])
    from avatar_steps.cameras import look_at

    R, t = look_at([1.0, 1.2, 2.5], [0, 0.9, 0])
    cam = Camera("c", 256, 512, K, R, t)
    X = np.random.default_rng(0).uniform([-0.3, 0.2, -0.3], [0.3, 1.6, 0.3], (50, 3))
    uv, z = cam.project(X)
    np.testing.assert_allclose(mapping.unproject(cam, uv, z), X, atol=1e-9)
    shifted = uv + [3.0, -2.0]
    Y = mapping.unproject(cam, shifted, z)
    uv2, z2 = cam.project(Y)
    np.testing.assert_allclose(z2, z, atol=1e-9)
    np.testing.assert_allclose(uv2, shifted, atol=1e-9)


def test_harmonic_fill_interpolates():
    # A strip of triangles: values fixed at both ends, linear in between.
    n = 10
    F = []
    for i in range(n - 1):
        a, b, c, d = 2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3
        F += [[a, c, b], [b, c, d]]
    known = np.zeros(2 * n, bool)
    known[[0, 1, -2, -1]] = True
    vals = np.zeros((2 * n, 1))
    vals[-2:] = 9.0
    out = mapping.harmonic_fill(np.array(F), 2 * n, known, vals)
    assert np.all(np.diff(out[::2, 0]) > 0) and abs(out[8, 0] - 4.0) < 0.6


def _avatar(cams, masks, hull_res, aligned):
    h = hull.visual_hull(cams, masks, hull_res)
    hv, hf = hull.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    sub = divide.subject_part_maps(cams, masks, hv, hf, divide.label_points(hv, aligned.vertices, aligned.parts))
    views = reference.render_views(aligned.vertices, aligned.faces, aligned.parts, cams)
    rigid = [body.PARTS.index(p) for p in body.RIGID_PARTS]
    return mapping.reshape_paper(
        aligned.vertices,
        aligned.faces,
        cams,
        [v.part for v in views],
        [v.depth for v in views],
        sub,
        len(body.PARTS),
        10,
        rigid,
        aligned.parts,
    )


@pytest.fixture(scope="module")
def wolf_avatar(wolf_views):
    from avatar_steps import skeleton, slicing

    cams, masks, _ = wolf_views
    h = hull.visual_hull(cams, masks, 128)
    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    sk = skeleton.fit_skeleton(h.occupancy, h.grid, sl)
    al = reference.align(reference.make_reference(), sk.joints, sk.height)
    return al, _avatar(cams, masks, 128, al)


def test_wolf_avatar(wolf_avatar, wolf_views, wolf_mesh):
    al, res = wolf_avatar
    cams, masks, _ = wolf_views
    before = evaluate.surface_metrics(al.vertices, al.faces, *wolf_mesh, n=50_000)
    after = evaluate.surface_metrics(res.vertices, al.faces, *wolf_mesh, n=50_000)
    assert after["surface_mean_m"] < before["surface_mean_m"]
    assert after["surface_mean_m"] <= 0.012, after
    assert after["surface_p95_m"] <= 0.035, after
    views = reference.render_views(res.vertices, al.faces, al.parts, cams)
    ious = [reference.silhouette_iou(v.mask, m) for v, m in zip(views, masks)]
    assert np.mean(ious) >= 0.92, ious


def test_avatar_is_a_valid_surface(wolf_avatar):
    import open3d as o3d

    al, res = wolf_avatar
    assert np.all(np.isfinite(res.vertices))

    def mesh(V):
        return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V), o3d.utility.Vector3iVector(al.faces))

    before, after = mesh(al.vertices), mesh(res.vertices)
    # Topology is the reference's, so edge-manifoldness is kept by construction; check it anyway.
    assert after.is_edge_manifold() == before.is_edge_manifold()
    limbs = [body.PARTS.index(p) for p in body.PARTS if p.startswith(("l_", "r_"))]
    in_limbs = np.isin(al.parts[al.faces], limbs).all(axis=1)

    def limb_intersections(m):
        pairs = np.asarray(m.get_self_intersecting_triangles())
        return int(np.sum(in_limbs[pairs].all(axis=1))) if len(pairs) else 0

    assert limb_intersections(after) <= limb_intersections(before)


@pytest.mark.parametrize("name", POSES)
def test_pose_avatars(name, pose_fits):
    ds, _, sk = pose_fits[name]
    al = reference.align(reference.make_reference(), sk.joints, sk.height)
    res = _avatar(ds.cameras, ds.masks, 128, al)
    after = evaluate.surface_metrics(res.vertices, al.faces, ds.body.vertices, ds.body.faces, n=30_000)
    assert after["surface_mean_m"] <= 0.020, after

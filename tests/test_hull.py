"""The visual hull on wolf: accuracy against the truth, containment, backends agreeing."""

import numpy as np
import pytest

from avatar_steps import evaluate, hull
from avatar_steps.cameras import Camera
from avatar_steps.dataset import select_views
from avatar_steps.hull import fill as hull_fill
from avatar_steps.hull import octree as hull_octree


def _scores(cams, masks, mesh, resolution, **kw):
    h = hull.visual_hull(cams, masks, resolution, **kw)
    truth = evaluate.voxelize_mesh(*mesh, h.grid)
    return h, evaluate.hull_scores(h.occupancy, truth)


def _subset(cams, masks, k):
    idx = select_views(len(cams), k)
    return [cams[i] for i in idx], [masks[i] for i in idx]


def test_hull_8_views_128(wolf_views, wolf_mesh):
    cams, masks, _ = wolf_views
    _, s = _scores(cams, masks, wolf_mesh, 128)
    assert s["hull_iou"] >= 0.85, s


def test_hull_4_views_128(wolf_views, wolf_mesh):
    cams, masks = _subset(*wolf_views[:2], 4)
    assert len(cams) == 4
    _, s = _scores(cams, masks, wolf_mesh, 128)
    assert s["hull_iou"] >= 0.65, s


def test_conservative_hull_covers_the_truth(wolf_views, wolf_mesh):
    cams, masks, _ = wolf_views
    hc, s = _scores(cams, masks, wolf_mesh, 128, conservative=True)
    assert s["hull_gt_covered"] >= 0.999, s
    # It contains the centre-sampled hull on the same grid.
    h = hull.visual_hull(cams, masks, 128, grid=hc.grid)
    assert not np.any(h.occupancy & ~hc.occupancy)


@pytest.mark.parametrize("resolution", [48, 128])
def test_cpu_and_gl_backends_agree(wolf_views, resolution):
    cams, masks, _ = wolf_views
    a = hull.visual_hull(cams, masks, resolution, backend="cpu", fill=False)
    b = hull.visual_hull(cams, masks, resolution, backend="gl", grid=a.grid, fill=False)
    agree = (a.occupancy == b.occupancy).mean()
    assert agree >= 0.9999, agree
    assert a.occupancy.sum() > 1000


def test_plane_sweep_equals_projecting_every_voxel(wolf_views):
    """The homography sweep against a plain per-voxel projection (nearest pixel)."""
    cams, masks, _ = wolf_views
    h = hull.visual_hull(cams, masks, 64, fill=False)
    g = h.grid
    C = np.stack(np.meshgrid(*(g.centers(a) for a in range(3)), indexing="ij"), -1).reshape(-1, 3)
    inside = np.ones(len(C), bool)
    for c, m in zip(cams, masks):
        uv, _ = c.project(C)
        p = np.floor(uv + 0.5).astype(int)
        ok = (p[:, 0] >= 0) & (p[:, 1] >= 0) & (p[:, 0] < c.width) & (p[:, 1] < c.height)
        hit = np.zeros(len(C), bool)
        hit[ok] = m[p[ok, 1], p[ok, 0]]
        inside &= hit
    agree = (inside.reshape(g.shape) == h.occupancy).mean()
    assert agree >= 0.999, agree


def test_box_contains_the_subject(wolf_views, wolf_mesh):
    cams, _, truth = wolf_views
    lo, hi = hull.silhouette_box(cams, truth)
    v = wolf_mesh[0]
    assert np.all(v >= lo - 1e-6) and np.all(v <= hi + 1e-6)
    # ...and is tight: within 10 cm of the subject's own box (it bounds the frustums, not the body).
    assert np.all(v.min(0) - lo < 0.10) and np.all(hi - v.max(0) < 0.10)


def test_box_is_highs_box_and_refuses_frustums_that_miss(wolf_views, monkeypatch):
    from avatar_steps.hull import grid

    cams, _, truth = wolf_views
    lo, hi = hull.silhouette_box(cams, truth)
    # HiGHS on the same half-spaces, scaled to metres (its tolerance is absolute).
    A, b = grid.frustum_rows(cams, truth)
    n = np.linalg.norm(A, axis=1)
    A, b = A / n[:, None], b / n
    for ax in range(3):
        e = np.eye(3)[ax]
        assert abs(grid._highs(e, A, b, 100.0)[ax] - lo[ax]) < 1e-9
        assert abs(grid._highs(-e, A, b, 100.0)[ax] - hi[ax]) < 1e-9
    # Where the simplex loses a program to rounding, HiGHS solves it: the same box.
    monkeypatch.setattr("cv2.solveLP", lambda c, C, eps: (-3, np.zeros(3)))
    lo2, hi2 = hull.silhouette_box(cams, truth)
    assert np.abs(lo2 - lo).max() < 1e-9 and np.abs(hi2 - hi).max() < 1e-9
    monkeypatch.undo()
    # Two opposite views, each seeing the subject only at its own left edge: parallel wedges.
    i, j = 0, len(cams) // 2
    edge = [np.zeros_like(truth[i]), np.zeros_like(truth[j])]
    for m in edge:
        m[m.shape[0] // 2 : m.shape[0] // 2 + 4, :4] = True
    with pytest.raises(ValueError, match="frustums do not intersect"):
        hull.silhouette_box([cams[i], cams[j]], edge)
    A, b = grid.frustum_rows([cams[i], cams[j]], edge)
    assert grid._highs(np.eye(3)[0], A, b, 100.0) is None


def test_box_agrees_with_highs_on_random_cameras():
    """300 sets of 3 to 16 random cameras around a random box, some masks shifted off it."""
    from avatar_steps.cameras import look_at
    from avatar_steps.hull import grid

    rng = np.random.default_rng(7)
    worst, refused = 0.0, 0
    for trial in range(300):
        W, H = (int(v) for v in rng.integers(100, 1200, 2))
        f = rng.uniform(0.5, 3) * max(W, H)
        K = np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]])
        centre = rng.normal(0, 0.3, 3) + [0, 0.9, 0]
        cams, masks = [], []
        for i in range(int(rng.integers(3, 17))):
            az, el, r = rng.uniform(0, 2 * np.pi), rng.uniform(-0.5, 0.8), rng.uniform(1.5, 6)
            eye = centre + r * np.array([np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)])
            cams.append(Camera(f"view_{i:02d}", W, H, K, *look_at(eye, centre + rng.normal(0, 0.1, 3))))
            uv, _ = cams[-1].project(centre + rng.uniform(-0.3, 0.3, (50, 3)) * [1, 3, 1])
            uv = np.clip(np.round(uv + (rng.normal(0, 50, 2) if trial % 4 == 0 else 0)), 0, [W - 1, H - 1]).astype(int)
            m = np.zeros((H, W), bool)
            m[uv[:, 1].min() : uv[:, 1].max() + 1, uv[:, 0].min() : uv[:, 0].max() + 1] = True
            masks.append(m)
        A, b = grid.frustum_rows(cams, masks)
        n = np.linalg.norm(A, axis=1)  # rows in metres: HiGHS's tolerance is absolute
        want = [grid._highs(s * e, A / n[:, None], b / n, 100.0) for e in np.eye(3) for s in (1, -1)]
        if any(x is None for x in want):
            with pytest.raises(ValueError, match="frustums do not intersect"):
                hull.silhouette_box(cams, masks)
            refused += 1
            continue
        lo, hi = hull.silhouette_box(cams, masks)
        got = [v for ax in range(3) for v in (lo[ax], hi[ax])]
        worst = max(worst, max(abs(g - x[k // 2]) for k, (g, x) in enumerate(zip(got, want))))
    assert worst < 1e-9 and 0 < refused < 150, (worst, refused)


def test_hole_filling_closes_a_cavity():
    occ = np.zeros((9, 9, 9), bool)
    occ[1:8, 1:8, 1:8] = True
    occ[3:6, 3:6, 3:6] = False
    filled = hull.fill_holes(occ)
    assert filled[4, 4, 4] and filled.sum() == 7**3
    # A tunnel open to the outside stays open.
    occ[4, 4, :] = False
    assert not hull.fill_holes(occ)[4, 4, 4]


def test_hull_mesh_is_in_world_frame(wolf_views, wolf_mesh):
    cams, masks, _ = wolf_views
    h = hull.visual_hull(cams, masks, 64)
    v, f = hull.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    assert len(f) > 1000
    lo, hi = wolf_mesh[0].min(0), wolf_mesh[0].max(0)
    assert np.all(np.abs(v.min(0) - lo) < 2 * h.grid.voxel_size + 0.02)
    assert np.all(np.abs(v.max(0) - hi) < 2 * h.grid.voxel_size + 0.02)


# ---------------------------------------------------------------- the octree (coarse to fine)
def _cube_grid(n, shape=None):
    """The benchmark's cubic 2 m box at n voxels a side (or another shape of the same voxels)."""
    return hull.Grid(np.array([-1.0, -0.1, -1.0]), 2.0 / n, tuple(shape or (n, n, n)))


def _tight_grid(cams, masks, resolution):
    return hull.make_grid(*hull.silhouette_box(cams, masks), resolution)


def _dense_centre_samples(cams, masks, grid):
    """Every voxel centre projected into every view (nearest pixel, floor(x + 0.5)), per voxel."""
    vs = grid.voxel_size
    M = np.diag([vs, vs, vs, 1.0])
    M[:3, 3] = np.asarray(grid.origin) + 0.5 * vs
    ijk = np.indices(grid.shape).reshape(3, -1)
    X = np.vstack([ijk, np.ones(ijk.shape[1])])
    inside = np.ones(X.shape[1], bool)
    uvs = []
    for c, m in zip(cams, masks):
        h = (c.P @ M) @ X
        uv = h[:2] / h[2]
        uvs.append(uv)
        p = np.floor(uv + 0.5).astype(np.int64)
        ok = (p[0] >= 0) & (p[1] >= 0) & (p[0] < c.width) & (p[1] < c.height)
        hit = np.zeros(X.shape[1], bool)
        hit[ok] = m[p[1, ok], p[0, ok]]
        inside &= hit
    return inside.reshape(grid.shape), np.stack(uvs).reshape(len(cams), 2, *grid.shape)


@pytest.mark.parametrize("grid_kind", ["tight64", "tight100", "cube64", "cube_odd"])
def test_octree_conservative_is_identical_to_the_footprint_sweep(wolf_views, grid_kind):
    """Voxel for voxel, on power-of-two and other grid shapes."""
    cams, masks, _ = wolf_views
    grid = {
        "tight64": lambda: _tight_grid(cams, masks, 64),  # (49, 66, 21)
        "tight100": lambda: _tight_grid(cams, masks, 100),  # (75, 102, 31)
        "cube64": lambda: _cube_grid(64),
        "cube_odd": lambda: _cube_grid(96, (77, 90, 65)),
    }[grid_kind]()
    ref = hull.carve_conservative(cams, masks, grid) >= len(cams)
    got = hull.carve_octree(cams, masks, grid, conservative=True)
    assert got.shape == grid.shape and got.dtype == bool
    assert ref.sum() > 1000
    assert np.array_equal(got, ref), int((got != ref).sum())


@pytest.mark.parametrize("views", [1, 2, 3, 5])
def test_octree_conservative_identical_with_fewer_views(wolf_views, views):
    cams, masks = _subset(*wolf_views[:2], views)
    grid = _tight_grid(*wolf_views[:2], 64)
    ref = hull.carve_conservative(cams, masks, grid) >= len(cams)
    assert np.array_equal(hull.carve_octree(cams, masks, grid, conservative=True), ref)
    ref_c = hull.carve_cpu(cams, masks, grid) >= len(cams)
    assert np.array_equal(hull.carve_octree(cams, masks, grid), ref_c)


def test_octree_equals_testing_every_voxel(wolf_views):
    """The coarse classification never decides wrongly: the octree gives exactly what its voxel
    test gives on every voxel of the grid (a non-power-of-two box)."""
    cams, masks, _ = wolf_views
    grid = _cube_grid(160, (123, 150, 97))
    dense, _ = _dense_centre_samples(cams, masks, grid)
    got = hull.carve_octree(cams, masks, grid)
    assert dense.sum() > 10000
    assert np.array_equal(got, dense), int((got != dense).sum())


@pytest.mark.parametrize("resolution", [128, 256])
def test_octree_agrees_with_the_plane_sweep(wolf_views, resolution):
    """Centre mode against ``carve_cpu``: equal but for exact half-pixel ties, which the two
    round from floats a few ulps apart (the 45-degree views put the grid's diagonal planes
    on the principal point's column x.5)."""
    cams, masks, _ = wolf_views
    grid = _cube_grid(resolution)
    sweep = hull.carve_cpu(cams, masks, grid) >= len(cams)
    got = hull.carve_octree(cams, masks, grid)
    agree = float((got == sweep).mean())
    print(f"octree vs plane sweep at {resolution}^3: agreement {agree:.7f}, {int((got != sweep).sum())} voxels differ")
    assert agree >= 0.99999, agree
    diff = np.argwhere(got != sweep)
    if len(diff):
        _, uv = _dense_centre_samples(cams, masks, grid)
        u = uv[:, :, diff[:, 0], diff[:, 1], diff[:, 2]]  # (views, 2, n)
        tie = np.abs(u - np.floor(u) - 0.5) < 1e-6
        assert tie.any(axis=(0, 1)).all(), "a disagreement that is not a rounding tie"


@pytest.mark.parametrize("resolution", [64, 128])
def test_octree_backend_is_the_cpu_hull(wolf_views, resolution):
    """visual_hull's default backend gives the plane sweep's hull on wolf (with and without filling)."""
    cams, masks, _ = wolf_views
    for fill in (False, True):
        a = hull.visual_hull(cams, masks, resolution, backend="cpu", fill=fill)
        b = hull.visual_hull(cams, masks, resolution, grid=a.grid, fill=fill)
        assert b.count is None and a.count is not None
        assert np.array_equal(a.occupancy, b.occupancy), int((a.occupancy != b.occupancy).sum())
    c = hull.visual_hull(cams, masks, resolution, backend="cpu", conservative=True)
    d = hull.visual_hull(cams, masks, resolution, backend="octree", conservative=True, grid=c.grid)
    assert np.array_equal(c.occupancy, d.occupancy)


def test_unknown_backend_is_refused(wolf_views):
    cams, masks, _ = wolf_views
    with pytest.raises(ValueError, match="octree, cpu or gl"):
        hull.visual_hull(cams, masks, 32, backend="cuda")


def _one_camera(width=64, height=48, f=60.0, t=(0.0, 0.0, 3.0)):
    from avatar_steps.cameras import Camera

    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])
    return Camera("c0", width, height, K, np.eye(3), np.array(t))


@pytest.mark.parametrize("conservative", [False, True])
def test_octree_edge_cases(conservative):
    cam = _one_camera()
    box = hull.Grid(np.array([-1.0, -1.0, -1.0]), 2.0 / 24, (24, 24, 24))
    ref = hull.carve_conservative if conservative else hull.carve_cpu

    def both(masks, grid, cams=(cam,)):
        got = hull.carve_octree(list(cams), masks, grid, conservative=conservative)
        want = ref(list(cams), masks, grid) >= len(cams)
        assert got.shape == grid.shape and got.dtype == bool
        assert np.array_equal(got, want), int((got != want).sum())
        return got

    # An empty silhouette: nothing.
    assert not both([np.zeros((48, 64), bool)], box).any()
    # A silhouette covering the whole image: the voxels in the frustum, and not the ones beyond it
    # (the box is wider than the image: the octree must not call those full).
    full = both([np.ones((48, 64), bool)], box)
    assert 0 < full.sum() < full.size
    # A single foreground pixel; one on the image's corner.
    one = np.zeros((48, 64), bool)
    one[20, 30] = True
    both([one], box)
    corner = np.zeros((48, 64), bool)
    corner[0, 0] = True
    both([corner], box)
    # Degenerate grids: one voxel, one row, a flat slab.
    for shape in [(1, 1, 1), (1, 1, 37), (37, 1, 1), (5, 40, 3)]:
        both([np.ones((48, 64), bool)], hull.Grid(np.array([-0.3, -0.3, -0.3]), 0.6 / max(shape), shape))
    # A box reaching behind the camera (the camera inside the grid): that view classifies no
    # cell, and every voxel of it is tested as the sweeps test it.
    near = _one_camera(t=(0.0, 0.0, 0.5))
    disk = np.zeros((48, 64), bool)
    disk[10:40, 15:50] = True
    both([disk], box, cams=(near,))
    both([disk, disk], box, cams=(near, cam))


def test_hole_filling_by_blocks_matches_plain_labelling(monkeypatch):
    """fill_holes labels large crops by 4^3 blocks; it must equal one labelling of the empty space."""
    from scipy.ndimage import label

    def plain(occ):
        lab, _ = label(~occ)
        border = np.concatenate([lab[[0, -1]].ravel(), lab[:, [0, -1]].ravel(), lab[:, :, [0, -1]].ravel()])
        outside = np.zeros(lab.max() + 1, bool)
        outside[border] = True
        outside[0] = False
        return ~outside[lab]

    rng = np.random.default_rng(3)
    for _ in range(60):
        shape = tuple(4 * rng.integers(1, 7, 3))
        occ = rng.random(shape) < rng.uniform(0.3, 0.85)
        cav = hull_fill._cavities_by_blocks(occ)
        assert np.array_equal(plain(occ), occ if cav is None else occ | cav)
    # A hull with cavities punched into it, off-centre in a bigger box, by both paths.
    occ = np.zeros((150, 170, 160), bool)
    zz, yy, xx = np.ogrid[:150, :170, :160]
    occ |= (zz - 70) ** 2 + (yy - 90) ** 2 + (xx - 60) ** 2 < 50**2
    occ[60:64, 80:83, 50:58] = False  # a cavity
    occ[90, 100, 70] = False  # a one-voxel cavity
    occ[68:72, 88:92, 0:60] = False  # a tunnel to the border: stays open
    want = plain(occ)
    assert want[62, 81, 55] and want[90, 100, 70] and not want[70, 90, 30]
    for direct in (hull_fill._FILL_DIRECT, 0):
        monkeypatch.setattr(hull_fill, "_FILL_DIRECT", direct)
        assert np.array_equal(hull.fill_holes(occ), want)


def test_octree_on_random_cameras_and_shapes():
    """Cameras at random poses (skewed, off-centre K, near and far, some close to the box) over
    random blobs: the octree equals testing every voxel, and the footprint sweep exactly."""
    from scipy.spatial.transform import Rotation

    from avatar_steps.cameras import Camera

    rng = np.random.default_rng(7)
    for trial in range(12):
        centres = rng.uniform(-0.4, 0.4, (4, 3))
        radii = rng.uniform(0.1, 0.3, 4)
        cams, masks = [], []
        for v in range(int(rng.integers(1, 6))):
            w, h = int(rng.integers(40, 120)), int(rng.integers(40, 120))
            f = rng.uniform(40, 150)
            K = np.array(
                [
                    [f, rng.uniform(-5, 5), rng.uniform(0, w - 1)],
                    [0, f * rng.uniform(0.8, 1.2), rng.uniform(0, h - 1)],
                    [0, 0, 1.0],
                ]
            )
            Rm = Rotation.from_rotvec(rng.normal(size=3) * rng.uniform(0, np.pi)).as_matrix()
            dist = rng.uniform(1.2, 4.0)
            t = np.array([0, 0, dist]) - Rm @ rng.normal(0, 0.05, 3)
            cam = Camera(f"c{v}", w, h, K, Rm, t)
            yy, xx = np.mgrid[:h, :w]
            m = np.zeros((h, w), bool)
            for c, r in zip(centres, radii):
                uv, z = cam.project(c[None])
                m |= (xx - uv[0, 0]) ** 2 + (yy - uv[0, 1]) ** 2 < (f * r / z[0]) ** 2
            if m.any():
                cams.append(cam)
                masks.append(m)
        if not cams:
            continue
        n = int(rng.integers(17, 70))
        shape = tuple(int(x) for x in rng.integers(max(1, n // 3), n + 1, 3))
        grid = hull.Grid(np.array([-0.7, -0.7, -0.7]), 1.4 / n, shape)
        dense, _ = _dense_centre_samples(cams, masks, grid)
        assert np.array_equal(hull.carve_octree(cams, masks, grid), dense), trial
        ref = hull.carve_conservative(cams, masks, grid) >= len(cams)
        assert np.array_equal(hull.carve_octree(cams, masks, grid, conservative=True), ref), trial


def test_foreground_box_holds_every_foreground_pixel():
    """The octree's crop box: every foreground pixel inside, at most 7 columns wider than the
    tight box on each side (8-pixel words), the tight box where rows are not whole words."""
    import cv2

    rng = np.random.default_rng(3)
    for width in (64, 100, 256, 257):
        for _ in range(20):
            m = np.zeros((50, width), np.uint8)
            x0, y0 = rng.integers(0, width - 1), rng.integers(0, 49)
            m[y0 : rng.integers(y0 + 1, 51), x0 : rng.integers(x0 + 1, width + 1)] = rng.random() < 0.5 or 1
            m[rng.integers(0, 50), rng.integers(0, width)] = 1
            x, y, w, h = hull_octree._foreground_box(m)
            tx, ty, tw, th = cv2.boundingRect(m)
            assert x <= tx and y <= ty and x + w >= tx + tw and y + h >= ty + th
            assert 0 <= x and x + w <= width and (y, h) == (ty, th)
            assert tx - x <= 7 and (x + w) - (tx + tw) <= 7
            if width % 8:
                assert (x, w) == (tx, tw)


def test_octree_projections_are_the_cameras(wolf_views):
    """The octree's stacked projections are Camera.P bit for bit (the voxel samples must round
    as the sweep's and the tests' dense projections do), for wolf's and random cameras."""
    from scipy.spatial.transform import Rotation

    cams, _, _ = wolf_views
    rng = np.random.default_rng(11)
    for k in range(40):
        K = np.array(
            [
                [rng.uniform(200, 2000), rng.uniform(-1, 1), rng.uniform(0, 1000)],
                [0.0, rng.uniform(200, 2000), rng.uniform(0, 1000)],
                [0.0, 0.0, 1.0],
            ]
        )
        cams = cams + [Camera(f"r{k}", 256, 512, K, Rotation.random(random_state=k).as_matrix(), rng.normal(size=3))]
    P = hull_octree._view_constants(cams, np.zeros(3), np.ones(3))[0]
    assert all(np.array_equal(p, c.P) for p, c in zip(P, cams))


def test_octree_with_silhouettes_at_the_frame(wolf_views):
    """Silhouettes touching the image's edges (their box copied with a ring of zeros) and
    others inside it (the mask read in place): still exactly the voxel test everywhere."""
    cams, masks, _ = wolf_views
    masks = [m.copy() for m in masks]
    masks[0][200:260, :6] = True  # the left edge
    masks[1][-4:, 100:140] = True  # the bottom edge
    masks[2][:3, :] = True  # the whole top row band
    grid = _cube_grid(96)
    dense, _ = _dense_centre_samples(cams, masks, grid)
    got = hull.carve_octree(cams, masks, grid)
    assert dense.sum() > 1000
    assert np.array_equal(got, dense), int((got != dense).sum())


def test_octree_with_an_empty_silhouette_is_empty(wolf_views):
    """One view without foreground: nothing projects into it, the hull is empty (no error)."""
    cams, masks, _ = wolf_views
    masks = [m.copy() for m in masks]
    masks[3][:] = False
    assert not hull.carve_octree(cams, masks, _cube_grid(32)).any()
    assert not hull.carve_octree(cams, masks, _cube_grid(32), conservative=True).any()

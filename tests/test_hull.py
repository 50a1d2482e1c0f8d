"""The visual hull on wolf: accuracy against the truth, containment, backends agreeing."""

import numpy as np
import pytest

from avatar_steps import evaluate, hull
from avatar_steps.io import select_views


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


def test_hole_filling_closes_a_cavity():
    occ = np.zeros((9, 9, 9), bool)
    occ[1:8, 1:8, 1:8] = True
    occ[3:6, 3:6, 3:6] = False
    filled = hull.fill_holes(occ)
    assert filled[4, 4, 4] and filled.sum() == 7 ** 3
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

"""The fit method: the body model fitted to the silhouettes, against the paper's mapping."""

import numpy as np
import pytest
from conftest import POSES

from avatar_steps import body, evaluate, freeform, hull, pipeline, reference, skeleton, slicing


def test_fast_identity_matches_the_library():
    """body.forward blends the shape targets itself; the library's own forward gives the same body."""
    m = body.model()
    p = m.get_rest_pose(batch_dims=(3,))
    p["shape"] = np.array([[0.5] * 6, [0.9, 0.45, 0.6, 0.5, 0.55, 0.5], [0.1, 0.9, 0.2, 0.8, 0.3, 0.7]])
    p["body_pose"] = p["body_pose"] + np.random.default_rng(0).normal(0, 0.1, p["body_pose"].shape)
    want = np.asarray(m.forward_vertices(**p))
    assert np.abs(body.forward(p) - want).max() < 1e-6
    idx = np.arange(0, want.shape[1], 7)
    assert np.abs(body.forward(p, vertex_indices=idx) - want[:, idx]).max() < 1e-6
    assert np.abs(body.forward(p, skeleton=True) - np.asarray(m.forward_skeleton(**p))).max() < 1e-6


def test_identity_is_kept_per_phenotype_read_only():
    """The whole mesh's identity state is computed once per phenotype (posing calls it three
    times) and handed out read-only, so that no caller can change another's."""
    shape = np.array([[0.3, 0.6, 0.5, 0.4, 0.7, 0.5]])
    a = body.identity(shape)
    b = body.identity(shape.copy())
    assert a is b and not a["rest_vertices"].flags.writeable
    body._IDENTITY.clear()
    c = body.identity(shape)
    assert c is not a and np.array_equal(c["rest_vertices"], a["rest_vertices"])


def test_the_smoothness_solve_is_the_direct_one():
    """The free-form layer solves its system permuted by a fill-reducing order found once per
    mesh; the offsets are those of a direct sparse solve."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    ref = reference.make_reference()
    n = len(ref.vertices)
    LtL, perm = freeform._smoothness(np.ascontiguousarray(ref.faces, np.int64), n)
    assert sorted(perm.tolist()) == list(range(n))
    w = (np.random.default_rng(1).random(n) < 0.1) + 1e-4
    rhs = np.random.default_rng(2).normal(size=(n, 3))
    L = freeform.mesh_laplacian(ref.faces, n)
    want = spsolve((sp.diags(w) + 30.0 * (L.T @ L)).tocsc(), rhs)
    from scipy.sparse.linalg import splu

    got = np.empty_like(rhs)
    got[perm] = splu((sp.diags(w[perm]) + 30.0 * LtL).tocsc(), permc_spec="NATURAL").solve(rhs[perm])
    assert np.abs(got - want).max() < 1e-9 * np.abs(want).max()


def _start(cams, masks, res=128):
    h = hull.visual_hull(cams, masks, res)
    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    sk = skeleton.fit_skeleton(h.occupancy, h.grid, sl)
    ref = reference.make_reference()
    al = reference.align(ref, sk.joints, sk.height)
    return h, al, pipeline.aligned_info(ref, al)


def _mpjpe(joints, truth):
    return float(np.mean(list(skeleton.joint_errors(joints, truth, skeleton.EVAL_JOINTS).values())))


@pytest.fixture(scope="module")
def wolf_truth(wolf):
    from avatar_steps import io

    return io.read_json(wolf / "gt" / "joints.json")["joints"]


@pytest.mark.parametrize("views, bound_mm", [(8, 2.0), (4, 4.0)])
def test_wolf_fit(views, bound_mm, wolf_views, wolf_mesh, wolf_truth):
    """Issue bars: 8 views <= 6 mm and MPJPE <= 3 cm, 4 views <= 12 mm; measured 0.7 and 1.5 mm."""
    cams, masks, _ = wolf_views
    idx = list(range(0, 8, 8 // views))
    cams, masks = [cams[i] for i in idx], [masks[i] for i in idx]
    h, al, info = _start(cams, masks)
    res, V, F, times, iou = pipeline.fit_stage(cams, masks, info, (h.occupancy, h.grid.origin, h.grid.voxel_size))
    got = evaluate.surface_metrics(V, F, *wolf_mesh, n=50_000)
    assert got["surface_mean_m"] <= bound_mm / 1000, got
    assert _mpjpe(res.joints, wolf_truth) <= 0.01
    assert iou >= 0.97
    assert np.all((res.shape >= 0) & (res.shape <= 1))
    # The free-form refinement keeps the body inside the hull (within a voxel and a half).
    d, _, origin, vs = freeform.hull_distance(h.occupancy, h.grid.origin, h.grid.voxel_size)
    assert np.percentile(freeform.trilinear(d, V, origin, vs), 99) <= 1.5 * vs


def test_freeform_does_not_undo_a_good_fit(wolf_views):
    """Moving the fitted outline by its disagreement with the masks raises the silhouette IoU."""
    cams, masks, _ = wolf_views
    h, al, info = _start(cams, masks)
    res, V0, F, _, iou0 = pipeline.fit_stage(cams, masks, info, None, None, freeform=0)
    V = freeform.refine_surface(V0, F, cams, masks, (h.occupancy, h.grid.origin, h.grid.voxel_size))
    iou = np.mean([reference.silhouette_iou(a, m) for a, m in zip(reference.silhouettes(V, F, cams), masks)])
    assert iou > iou0 + 0.005
    assert np.abs(V - V0).max() < 0.03  # offsets of a few millimetres, no fold-over jumps


def test_freeform_keeps_to_the_hull_only_inside_its_box(wolf_views):
    """A view that cuts the subject at its frame leaves the hull's box short of a hand: beyond the
    box nothing is known, and the layer must not pull the hand back onto the box (it did: the
    field's border value, 12 cm on clothed_dress's hands)."""
    cams, masks, _ = wolf_views
    h, al, info = _start(cams, masks)
    res, V0, F, _, _ = pipeline.fit_stage(cams, masks, info, None, None, freeform=0)
    vs, origin = h.grid.voxel_size, h.grid.origin
    cut = int((0.35 - origin[0]) / vs)  # the box ends at x = 0.35 m: the left hand beyond it
    beyond = V0[:, 0] > origin[0] + (cut + 2) * vs
    assert beyond.sum() > 500
    V = freeform.refine_surface(V0, F, cams, masks, (h.occupancy[:cut], origin, vs))
    assert np.abs(V - V0)[beyond].max() < 0.03, np.abs(V - V0)[beyond].max()


@pytest.mark.parametrize("name", POSES)
def test_fit_beats_the_paper_on_poses(name, pose_fits):
    """Issue bar: at least 30% lower mean surface error than the paper's mapping on every pose."""
    from test_mapping import _avatar

    ds, h, sk = pose_fits[name]
    ref = reference.make_reference()
    al = reference.align(ref, sk.joints, sk.height)
    paper = _avatar(ds.cameras, ds.masks, 128, al)
    _, V, F, _, _ = pipeline.fit_stage(
        ds.cameras, ds.masks, pipeline.aligned_info(ref, al), (h.occupancy, h.grid.origin, h.grid.voxel_size)
    )
    e_paper = evaluate.surface_metrics(paper.vertices, al.faces, ds.body.vertices, ds.body.faces, n=30_000)
    e_fit = evaluate.surface_metrics(V, F, ds.body.vertices, ds.body.faces, n=30_000)
    assert e_fit["surface_mean_m"] <= 0.7 * e_paper["surface_mean_m"], (e_fit, e_paper)


def test_a_small_gain_the_model_did_not_foresee_does_not_end_the_fit(tmp_path, monkeypatch):
    """sit_on_air from its refined skeleton's reference: the first step gains under 1 %, where the
    linear model foresaw far more. Ending there (``min_ratio=0``) left the body 3 px off the
    silhouettes; the fit goes on to a fraction of a pixel. Without the scale prior, as it was
    found: with it the search gives sit_on_air another start."""
    import yaml
    from conftest import REPO

    from avatar_steps import fit, posestarts, synthetic
    from avatar_steps.dataset import Dataset

    monkeypatch.setattr(fit, "SCALE_PRIOR", 0.0)
    path = REPO / "datasets_synthetic" / "sit_on_air.yaml"
    spec = synthetic.parse_spec(yaml.safe_load(path.read_text()), path)
    ds = synthetic.render_spec(spec)
    synthetic.write_dataset(ds, spec, tmp_path / "sit", path)
    rec = pipeline.run_pipeline(Dataset(tmp_path / "sit"), pipeline.Options(views=8), avatar=False)
    s = posestarts.aligned_start(*rec.skeleton.aligned)
    args = (rec.cameras, rec.masks, s["shape"], s["body_pose"], s["scale"], s["rotation"], s["translation"])
    stopped = fit.fit_body(*args, max_iterations=20, min_ratio=0.0)
    res = fit.fit_body(*args, max_iterations=20)
    assert stopped.evaluations <= 3 and stopped.rms_px > 2.0, (stopped.evaluations, stopped.rms_px)
    assert res.rms_px < 0.6 and _mpjpe(res.joints, ds.body.joints) < 0.01, (res.rms_px, res.evaluations)


def test_a_prior_row_is_squared_not_capped_by_the_robust_loss():
    """One unknown x, a data residual x - 10 and a prior 0.7 x (``plain=1``): the minimum of
    Huber(x - 10) + (0.7 x)^2 is where their slopes balance, x = k / 0.49 (k the Huber bound, the
    data residual beyond it). Reweighted too, the prior's slope would be capped under the data's
    and x would go to the data's 10."""
    from avatar_steps.lsq import HUBER_PX, levenberg_marquardt

    def evaluate(x, want_jac):
        r = np.array([x[0] - 10.0, 0.7 * x[0]])
        return r, np.array([[1.0], [0.7]]) if want_jac else None

    lo, hi = np.array([-np.inf]), np.array([np.inf])
    x, _, _ = levenberg_marquardt(evaluate, [0.0], lo, hi, max_iterations=50, tol=1e-12, plain=1)
    assert abs(x[0] - HUBER_PX / 0.49) < 1e-3, x
    x, _, _ = levenberg_marquardt(evaluate, [0.0], lo, hi, max_iterations=50, tol=1e-12)
    assert x[0] > 8.0, x

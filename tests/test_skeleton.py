"""Pose estimation on the synthetic sets: joint errors, left/right, front/back, clear refusals."""

import json

import numpy as np
import pytest
from conftest import POSES, REPO, run_cli
from scipy import ndimage

from avatar_steps import body, hull, pieces, skeleton, slicing
from avatar_steps.dataset import select_views
from avatar_steps.io import write_hull

SPECS = REPO / "datasets_synthetic"


def _fit(cams, masks, resolution):
    h = hull.visual_hull(cams, masks, resolution)
    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    return h, sl, skeleton.fit_skeleton(h.occupancy, h.grid, sl)


def test_wolf_8_views_128(wolf_views, wolf):
    cams, masks, _ = wolf_views
    _, _, sk = _fit(cams, masks, 128)
    truth = json.loads((wolf / "gt" / "joints.json").read_text())["joints"]
    e = skeleton.joint_errors(sk.joints, truth)
    assert len(e) == 14
    assert np.mean(list(e.values())) <= 0.05, e
    assert max(e.values()) <= 0.10, e
    # Left is the subject's left (+X for wolf, which faces +Z), front is front.
    assert sk.forward @ np.array([0, 0, 1.0]) > 0.95
    for j in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist"):
        assert sk.joints[f"l_{j}"][0] > sk.joints[f"r_{j}"][0], j
    assert sk.joints["l_toe_tip"][2] > sk.joints["l_ankle"][2]


def test_wolf_4_views_64(wolf_views, wolf):
    cams, masks, _ = wolf_views
    idx = select_views(len(cams), 4)
    _, _, sk = _fit([cams[i] for i in idx], [masks[i] for i in idx], 64)
    truth = json.loads((wolf / "gt" / "joints.json").read_text())["joints"]
    assert np.mean(list(skeleton.joint_errors(sk.joints, truth).values())) <= 0.08


@pytest.mark.parametrize("name", POSES)
def test_pose_specs(name, pose_fits):
    ds, _, sk = pose_fits[name]
    e = skeleton.joint_errors(sk.joints, ds.body.joints)
    assert np.mean(list(e.values())) <= 0.08, e
    # Left and right stay the subject's own, whichever way it faces.
    left = np.cross(skeleton.UP, sk.forward)
    true_left = ds.body.joints["l_hip"] - ds.body.joints["r_hip"]
    assert left @ true_left > 0


def test_boundaries_reported(wolf_views):
    cams, masks, _ = wolf_views
    _, _, sk = _fit(cams, masks, 96)
    for b in ("crotch", "neck", "l_armpit", "r_armpit", "l_elbow", "r_knee", "l_wrist"):
        assert b in sk.boundaries, b
    c = sk.boundaries["crotch"]["point"]
    assert sk.joints["l_knee"][1] < c[1] < sk.joints["vl1"][1]


def test_tracking_marks_crotch_and_armpits(wolf_views):
    cams, masks, _ = wolf_views
    h = hull.visual_hull(cams, masks, 128)
    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    splits = sorted(
        {round(float(sl.centroid[b, 1]), 2) for b in range(len(sl)) if "split" in sl.events[b] and sl.area[b] > 0.005}
    )
    # The torso splits into the legs at the crotch (~0.74 m) and from the arms at the armpits (~1.18 m).
    assert any(0.65 < y < 0.85 for y in splits), splits
    assert any(1.05 < y < 1.25 for y in splits), splits


def test_reference_constants_match_the_body_model():
    b = body.make_body()
    J, H = b.joints, b.vertices[:, 1].max()
    R = skeleton.REFERENCE
    d = lambda a, c: np.linalg.norm(J[a] - J[c]) / H  # noqa: E731
    assert abs(d("l_ankle", "l_knee") - R["shin"]) < 2e-3
    assert abs(d("l_knee", "l_hip") - R["thigh"]) < 2e-3
    assert abs(d("l_shoulder", "l_elbow") - R["upper_arm"]) < 2e-3
    assert abs(d("l_elbow", "l_wrist") - R["forearm"]) < 2e-3
    assert abs(J["l_hip"][1] / H - R["hip_height"]) < 2e-3
    assert abs(J["l_shoulder"][1] / H - R["shoulder_height"]) < 2e-3


# ---------------------------------------------------------------- refusals
@pytest.fixture(scope="module")
def wolf_hull(wolf_views):
    cams, masks, _ = wolf_views
    return hull.visual_hull(cams, masks, 64)


def _refuses(occ, grid, part):
    sl = slicing.track_blobs(slicing.slice_volume(occ, grid), grid.voxel_size)
    with pytest.raises(skeleton.SkeletonError) as e:
        skeleton.fit_skeleton(occ, grid, sl)
    assert e.value.part == part, str(e.value)
    return str(e.value)


def test_refuses_a_stray_blob(wolf_hull):
    occ = wolf_hull.occupancy.copy()
    occ[-13:-1, 5:17, -13:-1] = True  # a 30 cm box beside the body
    assert "one person" in _refuses(occ, wolf_hull.grid, "body")


def test_a_hull_cut_across_is_one_person(wolf_hull):
    """A band carved out of the hips (a garment the colour of the plate) leaves two pieces, one
    above the other: one person, not two; the same upper piece moved beside the legs is two."""
    occ = wolf_hull.occupancy.copy()
    ys = np.nonzero(occ.any(axis=(0, 2)))[0]
    cut = ys[0] + int(0.5 * len(ys))
    occ[:, cut : cut + 3] = False
    lab, n = ndimage.label(occ, structure=np.ones((3, 3, 3), bool))
    assert n >= 2
    pieces.check_one_body(occ, wolf_hull.grid.voxel_size)  # no refusal
    # The legs beside the upper body instead of under it (a grid widened along x): two bodies.
    legs, upper = occ.copy(), occ.copy()
    legs[:, cut:] = False
    upper[:, :cut] = False
    apart = np.concatenate([upper, np.zeros_like(occ[:8]), legs], axis=0)
    with pytest.raises(skeleton.SkeletonError, match="one person"):
        pieces.check_one_body(apart, wolf_hull.grid.voxel_size)


def _cut_lengthwise(mask: np.ndarray, width: int = 6) -> np.ndarray:
    """The silhouette with a vertical strip through its middle column erased, top to bottom (a
    garment the colour of the plate, missed down the whole body)."""
    cut = mask.copy()
    c = int(np.median(np.nonzero(mask)[1]))
    cut[:, c - width // 2 : c + width // 2] = False
    return cut


def test_a_view_that_cuts_the_body_in_two_is_left_out(wolf_views):
    """One view's silhouette cut lengthwise carves the hull into two halves side by side: refused
    as two bodies, unless that view is left out; the hull of the others is the body, nearly as
    all views carve it, and no other view is left out."""
    from avatar_steps.pipeline import MIN_POSE_VIEWS, Options, carve

    cams, masks, _ = wolf_views
    o = Options(resolution=96)
    whole = carve(cams, masks, o)
    cut = [_cut_lengthwise(m) if i == 2 else m for i, m in enumerate(masks)]
    assert not pieces.is_one_body(carve(cams, cut, o).occupancy, whole.grid.voxel_size)
    h, kept = pieces.one_body_views(carve, cams, cut, o, MIN_POSE_VIEWS)
    assert kept == [0, 1, 3, 4, 5, 6, 7], kept
    assert pieces.is_one_body(h.occupancy, h.grid.voxel_size)
    litres = [x.occupancy.sum() * x.grid.voxel_size**3 for x in (whole, h)]
    assert 1.0 <= litres[1] / litres[0] <= 1.06, litres
    # Consistent views keep every view; so do too few to leave one out, and 4 views at right
    # angles, of which 3 would leave a side unseen (front and back then look alike).
    assert pieces.one_body_views(carve, cams, masks, o, MIN_POSE_VIEWS)[1] == list(range(8))
    for few in ([0, 2, 5], [0, 2, 4, 6]):
        got = pieces.one_body_views(carve, [cams[i] for i in few], [cut[i] for i in few], o, MIN_POSE_VIEWS)
        assert got[1] == list(range(len(few))), (few, got[1])


def test_the_hull_command_writes_the_views_it_kept(wolf_views, tmp_path):
    """The hull stage leaves the cutting view out of the run folder (masks, cameras) and says so:
    on stderr and in timings.json, which the later stages and the metrics read."""
    from avatar_steps import io
    from avatar_steps import runfolder as rf

    cams, masks, _ = wolf_views
    seg, run = tmp_path / "seg", tmp_path / "run"
    rf.write_masks(seg / rf.MASKS, cams, [_cut_lengthwise(m) if i == 2 else m for i, m in enumerate(masks)])
    io.write_cameras(seg / rf.CAMERAS, cams)
    rc, _, err = run_cli("hull", seg, run, "--resolution", "96")
    assert rc == 0, err
    assert f"left out {cams[2].id}" in err, err
    kept = [c.id for c in rf.read_cameras(run)]
    assert kept == [c.id for i, c in enumerate(cams) if i != 2]
    assert sorted(p.stem for p in (run / rf.MASKS).glob("*.png")) == sorted(kept)
    assert io.read_json(run / rf.TIMINGS)["views_left_out"] == [cams[2].id]


def test_two_bodies_stay_two_whichever_view_is_left_out(wolf_hull, wolf_views):
    """Two people apart: leaving out any one view leaves them apart, so every view is kept (and
    the pose stage refuses the hull as two bodies)."""
    cams = wolf_views[0]
    occ = wolf_hull.occupancy
    two = hull.Hull(np.concatenate([occ, np.zeros_like(occ[:8]), occ], axis=0), wolf_hull.grid)
    calls = []

    def carve(cams, masks, options):
        calls.append(len(cams))
        return two

    h, kept = pieces.one_body_views(carve, cams, [None] * 8, None, 3)
    assert kept == list(range(8)) and h is two and calls == [8] + [7] * 8, calls


def test_small_phantoms_are_dropped(wolf_hull):
    occ = wolf_hull.occupancy.copy()
    occ[-4:-1, 5:8, -4:-1] = True  # a 7 cm blob: a hull phantom, not a body
    clean, removed = pieces.main_body(occ, wolf_hull.grid.voxel_size)
    assert len(removed) == 1 and not clean[-4:-1, 5:8, -4:-1].any()
    assert clean.sum() == wolf_hull.occupancy.sum()


def test_refuses_two_people(wolf_hull):
    occ = wolf_hull.occupancy
    two = np.concatenate([occ, np.zeros_like(occ[:8]), occ], axis=0)
    g = hull.Grid(wolf_hull.grid.origin, wolf_hull.grid.voxel_size, two.shape)
    assert "2 separate parts" in _refuses(two, g, "body")


def test_refuses_a_lying_body(wolf_hull):
    occ = np.ascontiguousarray(np.transpose(wolf_hull.occupancy, (1, 0, 2)))
    g = hull.Grid(wolf_hull.grid.origin, wolf_hull.grid.voxel_size, occ.shape)
    assert "lying" in _refuses(occ, g, "body")


def test_refuses_a_body_without_arms(wolf_views):
    cams, masks, _ = wolf_views
    h = hull.visual_hull(cams, masks, 64)
    occ = h.occupancy.copy()
    x = h.grid.centers(0)
    occ[np.abs(x) > 0.2] = False  # cut both arms off
    _refuses(occ, h.grid, "arms")


def test_refusal_keeps_slices_json(tmp_path, wolf_hull):
    run = tmp_path / "run"
    occ = wolf_hull.occupancy.copy()
    x = wolf_hull.grid.centers(0)
    occ[np.abs(x) > 0.2] = False
    write_hull(run / "hull.npz", occ, wolf_hull.grid.origin, wolf_hull.grid.voxel_size)
    rc, _, err = run_cli("slices", run)
    assert rc == 0, err
    rc, _, err = run_cli("skeleton", run)
    assert rc == 2
    line = err.strip().splitlines()[-1]
    assert "hull.npz" in line and "skeleton.arms" in line and "slices.json" in line
    assert not (run / "skeleton.json").exists()
    blobs = json.loads((run / "slices.json").read_text())["blobs"]
    assert len(blobs) > 50 and {
        "axis",
        "area",
        "centroid",
        "orientation",
        "alpha",
        "beta",
        "eccentricity",
        "track",
        "discontinuity",
    } <= set(blobs[0])

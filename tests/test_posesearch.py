"""The body model's pose search: where the geometric skeleton cannot read the hull, and left/right."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import REPO

from avatar_steps import body as body_mod
from avatar_steps import evaluate, hull, pieces, pipeline, posesearch, skeleton, synthetic
from avatar_steps import facing as facing_mod


def _render(name, views=8):
    p = REPO / "datasets_synthetic" / f"{name}.yaml"
    ds = synthetic.render_spec(synthetic.parse_spec(yaml.safe_load(p.read_text()), p))
    idx = np.linspace(0, len(ds.cameras), views, endpoint=False).astype(int)
    return ds, [ds.cameras[i] for i in idx], [ds.masks[i] for i in idx]


def _mpjpe(joints, truth):
    return float(np.mean(list(skeleton.joint_errors(joints, truth).values())))


@pytest.fixture(scope="module")
def dress():
    ds, cams, masks = _render("clothed_dress")
    h = hull.visual_hull(cams, masks, 128)
    return ds, cams, masks, h


def test_a_dress_gets_its_pose_from_the_search(dress):
    """The dress joins the legs: the geometric skeleton finds no crotch; the search poses the body."""
    ds, cams, masks, h = dress
    assert isinstance(pipeline.pose_stage(h.occupancy, h.grid).skeleton, skeleton.SkeletonError)
    pose = pipeline.pose_stage(h.occupancy, h.grid, cams, masks)
    sk = pose.skeleton
    assert isinstance(sk, skeleton.Skeleton) and sk.source == "search", sk
    assert _mpjpe(sk.joints, ds.body.joints) <= 0.04
    assert evaluate.swapped_limbs(sk.joints, ds.body.joints) == []
    ranked = sk.search["hypotheses"]
    assert len(ranked) >= 4 and sk.search["silhouette_iou"] >= posesearch.MIN_SEARCH_IOU
    data = skeleton.skeleton_to_json(sk)
    assert data["source"] == "search" and data["search"]["winner"] == sk.search["winner"]


def test_a_dress_is_fitted_at_the_scale_of_a_person(dress):
    """From the reference aligned to the true joints: without the scale prior the dress is
    explained by a body scaled up by over a fifth; with it the scale stays within 8 % of 1, where a
    person of the model's is, and the joints come out nearer the truth."""
    from avatar_steps import fit, posestarts, reference

    ds, cams, masks, _ = dress
    ref = reference.make_reference()
    al = reference.align(ref, ds.body.joints, float(ds.body.joints["head_top"][1]))
    s = posestarts.aligned_start(ref, al)
    args = (cams, masks, s["shape"], s["body_pose"], s["scale"], s["rotation"], s["translation"])
    held, free = fit.fit_body(*args), fit.fit_body(*args, scale_prior=0.0)
    assert held.similarity["scale"] < 1.08 and free.similarity["scale"] > 1.2, (held.similarity, free.similarity)
    assert _mpjpe(held.joints, ds.body.joints) < _mpjpe(free.joints, ds.body.joints)


def test_the_search_tells_left_from_right(wolf_views, wolf):
    """On the unclothed wolf the search alone (no geometric skeleton) finds the joints and their sides."""
    import json

    cams, masks, _ = wolf_views
    truth = json.loads((wolf / "gt" / "joints.json").read_text())["joints"]
    h = hull.visual_hull(cams, masks, 128)
    occ, _ = pieces.main_body(h.occupancy, h.grid.voxel_size)
    ps = posesearch.search_pose(cams, masks, occ, h.grid.origin, h.grid.voxel_size)
    assert _mpjpe(ps.joints, truth) <= 0.03
    assert evaluate.swapped_limbs(ps.joints, truth) == []
    # The body facing the other way fitted worse: the ranking of the facings is not a tie. A
    # twin ("yaw 180, turned") faces the other way from the start it is named after (yaw 0).

    def facing_of(name):
        f = name.split(",")[0]
        return f"yaw {(int(f[4:]) + 180) % 360}" if f.startswith("yaw ") and "turned" in name else f

    facing = facing_of(ps.winner)
    best = {}
    for x in ps.hypotheses:
        if "exchanged" not in x["name"]:
            f = facing_of(x["name"])
            best[f] = min(best.get(f, np.inf), x["cost"])
    others = [c for f, c in best.items() if f != facing]
    assert others and min(others) > 1.3 * best[facing], ps.hypotheses


def test_the_search_is_the_same_with_any_number_of_workers(wolf_views, monkeypatch):
    """The short fits shared among two forked workers give the very numbers of one process."""
    import os

    from avatar_steps import workers

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: no second worker")
    cams, masks, _ = wolf_views
    cams, masks = cams[::2], masks[::2]  # 4 views: the search's rounds alike, in less time
    h = hull.visual_hull(cams, masks, 64)
    occ, _ = pieces.main_body(h.occupancy, h.grid.voxel_size)
    found = {}
    for n in (1, 2):
        monkeypatch.setenv("AVATAR_STEPS_WORKERS", str(n))
        assert workers.worker_count() == n
        found[n] = posesearch.search_pose(cams, masks, occ, h.grid.origin, h.grid.voxel_size)
    one, two = found[1], found[2]
    assert len(one.hypotheses) >= 30 and one.winner == two.winner
    assert [x["cost"] for x in one.hypotheses] == [x["cost"] for x in two.hypotheses]
    assert all(np.array_equal(one.joints[k], two.joints[k]) for k in one.joints)
    assert np.array_equal(one.fit.vertices, two.fit.vertices)


_SEARCH_THEN_STOP = """
import sys
from pathlib import Path

import yaml

from avatar_steps import hull, interrupts, pieces, posesearch, synthetic

p = Path(sys.argv[1])
ds = synthetic.render_spec(synthetic.parse_spec(yaml.safe_load(p.read_text()), p))
cams, masks = ds.cameras[::2], ds.masks[::2]
h = hull.visual_hull(cams, masks, 64)
occ, _ = pieces.main_body(h.occupancy, h.grid.voxel_size)
with interrupts.handled():
    print("searching", flush=True)
    try:
        posesearch.search_pose(cams, masks, occ, h.grid.origin, h.grid.voxel_size)
    except KeyboardInterrupt as e:
        print(type(e).__name__, flush=True)
        sys.exit(130)
print("finished", flush=True)
"""


@pytest.mark.parametrize("sig, group", [("SIGINT", True), ("SIGTERM", False)], ids=["ctrl-c", "sigterm"])
def test_a_stopped_search_ends_with_its_workers(sig, group):
    """Ctrl-C (to the whole process group, as a terminal sends it) or SIGTERM (to the parent
    alone) in the middle of a search with two workers: the search stops within seconds, and
    no worker process is left behind."""
    import os
    import signal
    import subprocess
    import sys
    import time

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("one core: no second worker")
    env = {**os.environ, "AVATAR_STEPS_WORKERS": "2", "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-c", _SEARCH_THEN_STOP, str(REPO / "datasets_synthetic" / "wolf.yaml")]
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert p.stdout.readline().strip() == "searching"
    time.sleep(1.0)  # the first round's short fits are running in the workers
    workers = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()
    assert len(workers) >= 2, workers
    t = time.time()
    (os.killpg if group else os.kill)(p.pid, getattr(signal, sig))
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 130 and out.strip() == ("KeyboardInterrupt" if group else "Terminated"), (p.returncode, out)
    assert time.time() - t < 5, time.time() - t
    time.sleep(0.5)
    assert not [w for w in workers if os.path.exists(f"/proc/{w}")], "a worker outlived the search"


def test_the_workers_follow_the_environment(monkeypatch):
    from avatar_steps import workers

    monkeypatch.delenv("AVATAR_STEPS_WORKERS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # a workflow job of one thread: no more processes
    assert workers.worker_count() == 1
    monkeypatch.setenv("AVATAR_STEPS_WORKERS", "two")
    with pytest.raises(ValueError, match="AVATAR_STEPS_WORKERS: a whole number"):
        workers.worker_count()


def test_swapped_limbs_are_named():
    truth = {
        "l_shoulder": [0.2, 1.4, 0],
        "l_elbow": [0.3, 1.2, 0],
        "l_wrist": [0.35, 1.0, 0],
        "r_shoulder": [-0.2, 1.4, 0],
        "r_elbow": [-0.3, 1.2, 0],
        "r_wrist": [-0.35, 1.0, 0],
        "l_hip": [0.1, 0.9, 0],
        "l_knee": [0.1, 0.5, 0],
        "l_ankle": [0.1, 0.1, 0],
        "r_hip": [-0.1, 0.9, 0],
        "r_knee": [-0.1, 0.5, 0],
        "r_ankle": [-0.1, 0.1, 0],
    }
    assert evaluate.swapped_limbs(truth, truth) == []
    arms = dict(truth)
    for j in ("shoulder", "elbow", "wrist"):
        arms[f"l_{j}"], arms[f"r_{j}"] = truth[f"r_{j}"], truth[f"l_{j}"]
    assert evaluate.swapped_limbs(arms, truth) == ["arm"]


def test_hypotheses_face_across_the_chest():
    """A hull whose chest is wide along X gets facings along +Z and -Z, and every 45 degrees between."""
    occ = np.zeros((40, 90, 20), bool)
    occ[5:35, :, 4:16] = True  # 30 voxels wide in x, 12 deep in z
    y0, H, c, axis, ratio = facing_mod.hull_frame(occ, (0.0, 0.0, 0.0), 0.02)
    assert abs(abs(axis[0]) - 1) < 1e-6 and ratio > 2 and abs(H - 1.8) < 1e-9 and y0 == 0
    names = [h.name for h in posesearch.hypotheses(occ, (0.0, 0.0, 0.0), 0.02)]
    yaws = sorted({int(n.split(",")[0].split()[1]) for n in names})
    assert yaws == list(range(0, 360, 45)), names


@pytest.mark.parametrize("name", ["arms_crossed", "hands_on_hips"])
def test_arms_against_the_torso_get_a_pose(name, tmp_path):
    """Forearms folded across the torso or hands on the hips join the arms to the torso in the
    hull: the geometric skeleton cannot read them; the search (or the check) gives the pose, from
    the dataset's images as a user's run has it (8 views, 128^3)."""
    from avatar_steps.dataset import Dataset

    path = REPO / "datasets_synthetic" / f"{name}.yaml"
    spec = synthetic.parse_spec(yaml.safe_load(path.read_text()), path)
    ds = synthetic.render_spec(spec)
    synthetic.write_dataset(ds, spec, tmp_path / name, path)
    rec = pipeline.run_pipeline(Dataset(tmp_path / name), pipeline.Options(views=8, resolution=128), avatar=False)
    sk = rec.skeleton
    assert isinstance(sk, skeleton.Skeleton), sk
    assert _mpjpe(sk.joints, ds.body.joints) <= 0.04
    assert evaluate.swapped_limbs(sk.joints, ds.body.joints) == []


def test_a_body_facing_backwards_has_its_feet_outside():
    """Turned half a turn about its own vertical axis, the body casts nearly its own silhouettes
    in 4 views 90 degrees apart, but its feet point backwards, out of the silhouettes."""
    from scipy.spatial.transform import Rotation

    from avatar_steps import facing, mapping

    ds, cams, masks = _render("wolf", views=4)
    fields = mapping.silhouette_fields(masks)
    V = np.asarray(ds.body.vertices, float)
    c = (np.asarray(ds.body.joints["l_hip"]) + np.asarray(ds.body.joints["r_hip"])) / 2
    turned = (V - c) @ Rotation.from_euler("y", 180, degrees=True).as_matrix().T + c
    right, wrong = facing.feet_outside(V, cams, fields), facing.feet_outside(turned, cams, fields)
    assert right <= 0.05 and wrong >= 0.3, (right, wrong)


def test_each_arm_is_put_where_it_is_held():
    """One arm raised 53 degrees and straight, the other held out with its elbow bent 37 degrees:
    the first round turns both arms alike, so the search must move one arm, then the other (a
    search that moved one arm only left the raised wrist at the hip, 67 cm off)."""
    p = REPO / "datasets_synthetic" / "hands_on_hips.yaml"
    data = yaml.safe_load(p.read_text())
    data["subject"]["pose"] = {
        "upperarm01.L": [0.0, 0.0, 53.0],
        "lowerarm01.L": [-10.0, 0.0, 0.0],
        "upperarm01.R": [0.0, 0.0, -65.0],
        "lowerarm01.R": [0.0, 0.0, -37.0],
    }
    ds = synthetic.render_spec(synthetic.parse_spec(data, p))
    h = hull.visual_hull(ds.cameras, ds.masks, 128)
    occ, _ = pieces.main_body(h.occupancy, h.grid.voxel_size)
    ps = posesearch.search_pose(ds.cameras, ds.masks, occ, h.grid.origin, h.grid.voxel_size)
    errors = skeleton.joint_errors(ps.joints, ds.body.joints)
    assert _mpjpe(ps.joints, ds.body.joints) <= 0.02 and max(errors.values()) <= 0.05, (ps.winner, errors)
    assert evaluate.swapped_limbs(ps.joints, ds.body.joints) == []


@pytest.mark.parametrize("name", ["wolf", "step", "sit_on_air", "turned_torso", "lean", "arms_crossed"])
def test_what_no_standing_person_does(name):
    """facing.implausible names nothing on the true bodies of the specs (a knee bent 40 degrees,
    a torso turned, a lean), and names the body read the wrong way round: facing backwards (its
    knees and feet), or with its arms' or its legs' sides alone exchanged (its torso)."""
    p = REPO / "datasets_synthetic" / f"{name}.yaml"
    spec = synthetic.parse_spec(yaml.safe_load(p.read_text()), p)
    b = body_mod.make_body(spec.shape, spec.pose, spec.yaw_deg)
    J, V = b.joints, b.vertices
    assert facing_mod.implausible(J, V) == []
    # Reflected through its own coronal plane: what the twin facing backwards would have to be
    # to cast the same silhouettes, its knees and feet the wrong way.
    f = facing_mod.pelvis_forward(J)
    c = np.asarray(J["HumanoidRoot"], float)

    def reflect(P):
        P = np.asarray(P, float)
        return P - 2.0 * np.outer((P.reshape(-1, 3) - c) @ f, f).reshape(P.shape)

    turned = facing_mod.implausible({k: reflect(v) for k, v in J.items()}, reflect(V))
    assert "both feet pointing backwards" in turned, turned
    for limbs in (("arms",), ("legs",)):
        odd = facing_mod.implausible(facing_mod.mirrored(J, limbs))
        assert any(x.startswith("torso turned") for x in odd), (limbs, odd)


def _population_pose(tmp_path, member: int, views: int):
    """The pose stage of population member ``member`` (beyond the spec's 100 too: each member is
    drawn from its own stream) at ``views`` views, 128^3, through the segmentation as a user's
    run: (skeleton, the true body)."""
    from avatar_steps import io, population
    from avatar_steps.dataset import Dataset

    rel = "datasets_synthetic/population.yaml"
    data = io.read_yaml(REPO / rel)
    data["population"]["count"] = max(int(data["population"]["count"]), member + 1)
    spec = synthetic.parse_spec(population.population_member(data, member, rel), rel)
    ds = synthetic.render_spec(spec)
    synthetic.write_dataset(ds, spec, tmp_path / spec.name, rel)
    rec = pipeline.run_pipeline(
        Dataset(tmp_path / spec.name), pipeline.Options(resolution=128, views=views), avatar=False
    )
    assert isinstance(rec.pose.skeleton, skeleton.Skeleton), rec.pose.skeleton
    return rec.pose.skeleton, ds.body


def test_a_skeleton_with_its_legs_read_the_wrong_way_round_is_mended(tmp_path):
    """Calibration member 68 at 4 views: the geometric skeleton reads the legs the other way
    round from the arms. As read, its feet point backwards; its twin facing the other way has
    the arms' sides exchanged, and won on cost (each wrist a metre off, 30.8 cm MPJPE). The
    torso turned half a turn over the hips names the twin implausible, and the start with the
    legs alone exchanged fits best of all (3.0 cm)."""
    sk, body = _population_pose(tmp_path, 68, 4)
    assert evaluate.swapped_limbs(sk.joints, body.joints) == [], sk.search["winner"]
    assert _mpjpe(sk.joints, body.joints) <= 0.05
    assert facing_mod.implausible(sk.joints) == []


def test_the_second_finalist_gets_its_twin(tmp_path):
    """Member 103 (drawn beyond the population's 100) at 4 views: the second finalist faces
    backwards and has the lowest raised cost; with the leader's twin only it won (arms and legs
    swapped, 50 cm MPJPE); its own twin faces the right way and wins (4.0 cm)."""
    sk, body = _population_pose(tmp_path, 103, 4)
    assert evaluate.swapped_limbs(sk.joints, body.joints) == [], sk.search["winner"]
    assert _mpjpe(sk.joints, body.joints) <= 0.06


def test_the_winners_arms_are_refined_again(tmp_path):
    """Calibration member 34 at 4 views holds both arms out, the forearms bent forwards. Its
    leading finalist put both hands on the hips, which ends its arm refinement (both arms moved),
    and won so (6.5 cm MPJPE). Refined again from the winner's full-size fit, the right arm goes
    level and the left forearm forwards (0.6 cm)."""
    sk, body = _population_pose(tmp_path, 34, 4)
    assert evaluate.swapped_limbs(sk.joints, body.joints) == [], sk.search["winner"]
    assert _mpjpe(sk.joints, body.joints) <= 0.02, sk.search["winner"]


def test_the_arm_scan_finds_an_arm_no_alternative_reaches(tmp_path):
    """Calibration member 42 at 8 views, in a dress, holds its right arm out with the forearm
    bent up 47 degrees. No alternative's short fit left its basin: the winner's right wrist was
    20 cm off (4.4 cm MPJPE). The scan puts that arm at every pose of the grid; the best ones,
    fitted, find it (1.5 cm)."""
    sk, body = _population_pose(tmp_path, 42, 8)
    errors = skeleton.joint_errors(sk.joints, body.joints)
    assert "forearm" in sk.search["winner"].split(",")[-1], sk.search["winner"]
    assert _mpjpe(sk.joints, body.joints) <= 0.025 and max(errors.values()) <= 0.08, (sk.search["winner"], errors)


def test_the_scan_scores_each_pose_as_the_fit_does(wolf_views):
    """The scan's costs, of all poses skinned at once, are the fit's own robust cost at each (its
    data terms: the scale prior, the same for every pose, left out)."""
    from avatar_steps import fit, mapping, posestarts

    cams, masks, _ = wolf_views
    body = body_mod.pose_body(posestarts.START_SHAPE)
    start = posestarts.start_state(1.75, 0.0, (0.0, 0.0), 0.0, 0.0)
    h = posestarts.Hypothesis("start", start, result=fit.FitResult(body.vertices, {}, np.asarray(start["shape"]),
        start["body_pose"], {k: start[k] for k in ("scale", "rotation", "translation")}))  # fmt: skip
    grid = list(posestarts.ARM_GRID)[::7]
    poses = [posestarts.arm_start(h, k, "L").start["body_pose"] for k in grid]
    fields = mapping.silhouette_fields(masks)
    costs = fit.robust_costs(cams, masks, fields, start, poses)
    for bp, c in zip(poses, costs):
        one = fit.fit_body(cams, masks, start["shape"], bp, start["scale"], start["rotation"], start["translation"],
                           max_iterations=0, fields=fields, scale_prior=0.0)  # fmt: skip
        assert abs(c - one.cost[0]) <= 1e-6 * one.cost[0]
    assert len(set(np.round(costs))) == len(grid)  # the arm moved: every pose scores differently


def test_an_accepted_skeleton_is_moved_to_the_body_model(wolf_views, wolf):
    """The slices place wolf's joints within centimetres, the body model fitted from them within
    one: the accepted skeleton is refined, the slices' joints kept beside it, its sides unchanged,
    and its aligned reference the one the workflow's align stage makes from skeleton.json."""
    import json

    cams, masks, _ = wolf_views
    idx = pipeline.select_views(len(cams), 8)
    cams, masks = [cams[i] for i in idx], [masks[i] for i in idx]
    truth = json.loads((wolf / "gt" / "joints.json").read_text())["joints"]
    h = hull.visual_hull(cams, masks, 128)
    sk = pipeline.pose_stage(h.occupancy, h.grid, cams, masks).skeleton
    assert sk.source == "refined" and sk.search is None, sk.source
    read, moved = _mpjpe(sk.read, truth), _mpjpe(sk.joints, truth)
    assert moved <= 0.015 and moved <= 0.6 * read, (read, moved)
    assert evaluate.swapped_limbs(sk.joints, truth) == []
    # The model has no toe tips: each moves with its ankle, so the foot keeps the slices' direction.
    for s in "lr":
        tip, ankle = f"{s}_toe_tip", f"{s}_ankle"
        assert np.allclose(sk.joints[tip] - sk.joints[ankle], sk.read[tip] - sk.read[ankle])
    data = json.loads(json.dumps(skeleton.skeleton_to_json(sk)))
    assert data["source"] == "refined" and set(data["read_joints"]) == set(data["joints"])
    _, al = pipeline.align_stage(data["joints"], data["height_m"])
    assert np.array_equal(sk.aligned[1].vertices, al.vertices)

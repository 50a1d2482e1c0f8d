"""The input check: each damage of issue 9 is flagged with the right reason, view and numbers;
the shipped sets pass (captured-style ones doubtful at most)."""

import json

import pytest
import yaml
from conftest import REPO, run_cli

from avatar_steps import check, damage, synthetic


def _damaged(wolf, tmp_path, fn):
    d = damage.copy_dataset(wolf, tmp_path / "damaged")
    fn(d)
    return d


def _render(name, tmp_path_factory):
    p = REPO / "datasets_synthetic" / f"{name}.yaml"
    spec = synthetic.parse_spec(yaml.safe_load(p.read_text()), p)
    out = tmp_path_factory.mktemp("check") / name
    synthetic.write_dataset(synthetic.render_spec(spec), spec, out, p)
    return out


def _blocking(res):
    return [r for r in res.reasons if r.severity != "note"]


def test_wolf_is_good(wolf):
    res = check.check_folder(wolf)
    assert res.verdict == "good", res.lines()
    assert _blocking(res) == []
    s = res.summary
    assert s["views"] == 8 and s["max_direction_gap_deg"] == pytest.approx(45, abs=2)
    assert s["uncovered_max"] < check.EXPLAINED_MIN and s["culprit"] is None
    assert s["hull_iou_min"] > 0.93 and s["pose"] == "ok"
    assert s["left_forearm_clear_share"] >= 0.5 and s["right_forearm_clear_share"] >= 0.5
    for v in res.views.values():
        assert v["loo_iou"] > 0.88 and v["others_uncovered_without"] < check.EXPLAINED_MIN
    assert json.loads(json.dumps(res.to_json()))["verdict"] == "good"


@pytest.mark.parametrize("name", ["arms_forward", "legs_apart"])
def test_pose_specs_are_good(name, tmp_path_factory):
    res = check.check_folder(_render(name, tmp_path_factory))
    assert res.verdict == "good", res.lines()
    assert res.summary["uncovered_max"] < check.EXPLAINED_MIN and res.summary["pose"] == "ok"
    # legs_apart's hands reach the side borders of some views: noted, with the share outside.
    for r in res.reasons:
        assert r.code == "cut_by_frame" and r.severity == "note"
        assert r.details["border"] in ("left", "right") and r.value < check.CUT_NOTE_SHARE
    if name == "legs_apart":
        assert {r.view for r in res.reasons} >= {"view_00"}


@pytest.mark.parametrize("name,margin", [("roberto", 2), ("miki", 1)])
def test_captured_style_sets_are_doubtful_at_most(name, margin, tmp_path_factory):
    res = check.check_folder(_render(name, tmp_path_factory), margin_px=margin)
    assert res.verdict == "doubtful", res.lines()
    few = res.reason("few_directions")  # 4 views at 90 degrees: two outline directions
    assert few is not None and few.value == pytest.approx(90, abs=5) and few.threshold == check.MAX_DIRECTION_GAP_DEG
    assert res.summary["uncovered_max"] < check.UNUSABLE_MISSING


def test_missing_arm_names_the_mask(wolf, tmp_path):
    d = _damaged(wolf, tmp_path, lambda d: damage.paint_out_parts(d, "view_00"))
    res = check.check_folder(d)
    assert res.verdict == "unusable", res.lines()
    r = res.reason("mask_lacks_part")
    assert r is not None and r.view == "view_00" and r.severity == "unusable"
    assert r.value >= check.UNUSABLE_MISSING and r.threshold == check.UNUSABLE_MISSING
    # Without view_00 the other seven agree again; its own mask is covered (not a camera).
    assert r.details["uncovered_without"] < check.EXPLAINED_MIN
    assert r.details["own_uncovered"] < check.OWN_MISSING
    assert res.views["view_00"]["loo_excess"] > 0.08  # the others' hull shows the arm there
    assert res.reason("camera_misaligned") is None


def test_missing_hand_is_doubtful(wolf, tmp_path):
    d = _damaged(wolf, tmp_path, lambda d: damage.paint_out_parts(d, "view_00", ("l_hand",)))
    res = check.check_folder(d)
    r = res.reason("mask_lacks_part")
    assert res.verdict == "doubtful" and r is not None and r.view == "view_00", res.lines()
    assert check.EXPLAINED_MIN <= r.value < check.UNUSABLE_MISSING


def test_rotated_camera_names_the_camera(wolf, tmp_path):
    d = _damaged(wolf, tmp_path, lambda d: damage.rotate_camera(d, "view_02", 5.0))
    res = check.check_folder(d)
    assert res.verdict == "unusable", res.lines()
    r = res.reason("camera_misaligned")
    assert r is not None and r.view == "view_02" and r.severity == "unusable"
    # Re-registered: the others' hull matches view_02's mask after panning it by about 5 degrees
    # (f = 620 px: a 54 px shift of the image).
    assert r.value == pytest.approx(54, abs=6) and r.threshold == check.CAMERA_UNUSABLE_PX
    assert r.details["rotation_deg"] == pytest.approx(5.0, abs=0.7)
    assert r.details["uncovered"] > check.CAMERA_UNUSABLE_MISSING
    assert r.details["offset"]["iou_before"] < 0.3 < 0.85 < r.details["offset"]["iou_after"]
    assert r.details["uncovered_without"] < check.EXPLAINED_MIN
    assert res.reason("mask_lacks_part") is None


def test_cut_at_the_knees(wolf, tmp_path):
    d = _damaged(wolf, tmp_path, lambda d: damage.cut_at(d, "view_00", "knee"))
    res = check.check_folder(d)
    assert res.verdict == "unusable", res.lines()
    r = res.reason("cut_by_frame")
    assert r is not None and r.view == "view_00" and r.details["border"] == "bottom" and r.severity == "unusable"
    assert r.details["level_name"] == "the knees" and 0.2 < r.details["level_fraction"] < 0.33
    assert r.value > 0.05 and r.details["border_px"] >= 20  # two legs on the border row
    # The border is unknown, not background: the other views' legs are not carved away.
    assert res.summary["uncovered_max"] < check.EXPLAINED_MIN
    assert [x.code for x in _blocking(res)] == ["cut_by_frame"]


def test_two_views_are_unusable(wolf_views):
    cams, masks, _ = wolf_views
    res = check.check_dataset([cams[0], cams[4]], [masks[0], masks[4]])
    assert res.verdict == "unusable"
    r = res.reason("too_few_views")
    assert r.value == 2 and r.threshold == check.MIN_VIEWS
    assert res.summary["max_direction_gap_deg"] == pytest.approx(180)


def test_cli_check_exit_status_and_json(wolf, tmp_path):
    out = tmp_path / "check.json"
    rc, stdout, stderr = run_cli("check", wolf, "--views", "2", "--out", out)
    assert rc == 3, stderr
    lines = stdout.strip().splitlines()
    assert lines[0] == "verdict: unusable" and "too_few_views" in lines[1]
    data = json.loads(out.read_text())
    assert data["verdict"] == "unusable" and data["reasons"][0]["value"] == 2
    assert set(data["views"]) == {"view_00", "view_04"}
    rc, _, _ = run_cli("check", wolf, "--views", "2", "--no-fail")
    assert rc == 0
    rc, stdout, stderr = run_cli("check", tmp_path / "nothing")
    assert rc == 2 and stdout == "" and len(stderr.strip().splitlines()) == 1
    assert stderr.startswith("error: ") and "nothing" in stderr


def test_without_details_the_reasons_are_the_same(wolf, wolf_views, tmp_path):
    """The check after a reconstruction skips the leave-one-out hulls where no pixel goes
    uncovered; its reasons and verdict are the full check's, on a good and a damaged set."""
    cams, masks, _ = wolf_views
    good = check.check_dataset(cams, masks, details=False)
    assert good.verdict == "good" and _blocking(good) == [] and "loo_iou" not in good.views[cams[0].id]
    d = _damaged(wolf, tmp_path, lambda d: damage.paint_out_parts(d, "view_00"))
    full = check.check_folder(d)
    ds = check.dataset.Dataset(d)
    stubs = check.dataset.view_stubs(ds)
    m = check.dataset.segment_views(ds, stubs, check.dataset.segment_params(None))
    c, _ = check.dataset.dataset_cameras(ds, m)
    lean = check.check_dataset(c, m, details=False)
    assert lean.verdict == full.verdict == "unusable"
    assert [(r.code, r.view, r.value) for r in lean.reasons] == [(r.code, r.view, r.value) for r in full.reasons]

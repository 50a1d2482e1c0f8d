"""Plausibility before success: a subject too small for the pose stage is refused, the input
check's predictions of a failure become warnings in reconstruct (refusals with --strict), and an
avatar that disagrees with a silhouette is flagged (docs/reliability.md)."""

import json
import shutil
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from conftest import run_cli
from test_bad_inputs import _one_line
from test_hostile import digest

from avatar_steps import damage, io, plausibility
from avatar_steps.errors import InputError
from avatar_steps.pipeline import Options
from avatar_steps.silhouette import MIN_SUBJECT_PX, subject_heights_px
from avatar_steps.steps.reconstruct import plausibility_warnings


def _shrunk(src, dst, factor):
    """A copy of a dataset seen by cameras ``factor`` times coarser (images, plates, intrinsics)."""
    shutil.copytree(src, dst)
    shutil.rmtree(dst / "gt", ignore_errors=True)
    for f in list(dst.glob("images/*.png")) + list(dst.glob("backgrounds/*.png")):
        im = cv2.imread(str(f))
        cv2.imwrite(
            str(f), cv2.resize(im, (im.shape[1] // factor, im.shape[0] // factor), interpolation=cv2.INTER_AREA)
        )
    data = json.loads((dst / "cameras.json").read_text())
    for v in data["views"]:
        v["width"] //= factor
        v["height"] //= factor
        K = v["K"]
        K[0][0] /= factor
        K[1][1] /= factor
        K[0][2] = (K[0][2] + 0.5) / factor - 0.5
        K[1][2] = (K[1][2] + 0.5) / factor - 0.5
    (dst / "cameras.json").write_text(json.dumps(data))
    return dst


def test_subject_heights():
    m = np.zeros((50, 30), bool)
    m[10:41, 5:9] = True
    assert subject_heights_px([m, np.zeros((4, 4), bool)]) == [31, 0]


def test_a_far_subject_is_refused_not_mislabelled(wolf, tmp_path):
    # 256x512 views seen 6 times coarser: the subject is about 50 px tall (the pose stage read
    # such sets as a skeleton facing backwards with left and right swapped).
    d = _shrunk(wolf, tmp_path / "far", 6)
    before = digest(d)
    rc, _, err = run_cli("reconstruct", d, tmp_path / "run", "--resolution", "64")
    _one_line(rc, err, ["subject_height_px", f"at least {MIN_SUBJECT_PX} px"])
    assert not (tmp_path / "run").exists()
    assert digest(d) == before


def test_a_subject_twice_as_far_still_works(wolf, tmp_path):
    # The floor leaves room: the same set seen 2 times coarser (about 190 px tall) is read.
    d = _shrunk(wolf, tmp_path / "half", 2)
    rc, _, err = run_cli("reconstruct", d, tmp_path / "run", "--resolution", "64", "--no-avatar")
    assert rc == 0, err
    sk = json.loads((tmp_path / "run" / "skeleton.json").read_text())["joints"]
    assert sk["l_shoulder"][0] > sk["r_shoulder"][0]  # the subject faces +Z: its left is +X


@pytest.fixture(scope="module")
def extra_object(wolf, tmp_path_factory):
    """The wolf set with an object in one view that the others rule out (a doubtful set)."""
    d = damage.copy_dataset(wolf, tmp_path_factory.mktemp("obj") / "ds")
    damage.add_object(d, "view_01")
    return d


def test_check_findings_are_warnings(extra_object, tmp_path):
    rc, _, err = run_cli("reconstruct", extra_object, tmp_path / "run", "--resolution", "64", "--no-avatar", "--strict")
    assert rc == 0, err  # doubtful findings warn, even with --strict
    warnings = json.loads((tmp_path / "run" / "metrics.json").read_text())["warnings"]
    assert [(w["code"], w["view"]) for w in warnings] == [("mask_extra_region", "view_01")]
    assert "warning: doubtful: mask_extra_region [view_01]" in err


def test_strict_refuses_a_predicted_failure(monkeypatch):
    unusable = {"code": "camera_misaligned", "severity": "unusable", "view": "view_02", "message": "off by 54 px"}
    monkeypatch.setattr(plausibility, "check_warnings", lambda *a, **k: [unusable])
    rec = SimpleNamespace(cameras=[], masks=[], vertices=None)
    assert plausibility_warnings(rec, Options()) == [unusable]
    with pytest.raises(InputError, match="plausibility.camera_misaligned: off by 54 px; nothing written"):
        plausibility_warnings(rec, Options(), strict=True)


def test_avatar_disagreement(wolf):
    cams = io.read_cameras(wolf / "cameras.json")[:2]
    masks = [io.read_mask(wolf / "gt" / "masks" / f"{c.id}.png") for c in cams]
    gv, gf, _, _ = io.read_mesh(wolf / "gt" / "mesh.ply")
    assert plausibility.avatar_warnings(gv, gf, cams, masks) == []
    moved = gv + np.array([0.25, 0.0, 0.0])  # a quarter metre aside: the silhouettes disagree
    warnings = plausibility.avatar_warnings(moved, gf, cams, masks)
    assert [w["view"] for w in warnings] == [c.id for c in cams] + [None]
    assert warnings[-1]["code"] == "avatar_disagrees_overall"
    # A centimetre aside (IoU 0.86 and 0.90): every view over 0.8, their mean under 0.95.
    warnings = plausibility.avatar_warnings(gv + np.array([0.01, 0.0, 0.0]), gf, cams, masks)
    assert [(w["code"], w["severity"], w["view"]) for w in warnings] == [("avatar_disagrees_overall", "doubtful", None)]
    assert "by IoU 0.87" in warnings[0]["message"] and "on average" in warnings[0]["message"], warnings


def test_a_grey_image_against_a_colour_plate(wolf, tmp_path):
    # The colour difference of a grey image with a colour plate loses the subject's head.
    d = damage.copy_dataset(wolf, tmp_path / "ds")
    f = d / "images" / "view_03.png"
    cv2.imwrite(str(f), cv2.imread(str(f), cv2.IMREAD_GRAYSCALE))
    before = digest(d)
    rc, _, err = run_cli("reconstruct", d, tmp_path / "run", "--resolution", "64")
    _one_line(rc, err, ["images/view_03.png", "colour", "background plate"])
    assert not (tmp_path / "run").exists() and digest(d) == before


def test_broken_ground_truth_is_refused_before_the_work(wolf, tmp_path):
    d = damage.copy_dataset(wolf, tmp_path / "ds")
    (d / "gt" / "joints.json").write_text('{"joints": {"l_hip": [0, 1]}}')
    rc, _, err = run_cli("reconstruct", d, tmp_path / "run", "--resolution", "64")
    _one_line(rc, err, ["gt/joints.json", "l_hip"])
    assert not (tmp_path / "run").exists()

"""Bad input ends with one clear line naming file and field, status 2, and no partial output."""

import json
import shutil

import cv2
import numpy as np
import pytest
import yaml
from conftest import WOLF_SPEC, run_cli


@pytest.fixture
def bad(tmp_path, wolf):
    d = tmp_path / "wolf"
    shutil.copytree(wolf, d)
    return d


def _fails(args, *needles, out=None):
    rc, _, err = run_cli(*args)
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert rc == 2, err
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    if out is not None:
        assert not out.exists() or not any(out.rglob("*")), list(out.rglob("*"))
    return lines[0]


def _cams(d):
    return json.loads((d / "cameras.json").read_text())


def test_missing_image(bad, tmp_path):
    (bad / "images" / "view_03.png").unlink()
    out = tmp_path / "out"
    _fails(["reconstruct", bad, out, "--resolution", "32"], "view_03", "image", out=out)


def test_image_size_differs_from_camera(bad, tmp_path):
    p = bad / "images" / "view_02.png"
    img = cv2.imread(str(p))
    cv2.imwrite(str(p), cv2.resize(img, (200, 400)))
    out = tmp_path / "out"
    line = _fails(["reconstruct", bad, out, "--resolution", "32"], "view_02.png", "size 256x512", out=out)
    assert "200x400" in line


def test_broken_cameras_json(bad, tmp_path):
    text = (bad / "cameras.json").read_text()
    (bad / "cameras.json").write_text(text[: len(text) // 2])
    out = tmp_path / "out"
    _fails(["reconstruct", bad, out], "cameras.json", "valid JSON", out=out)


def test_nan_in_K(bad, tmp_path):
    cams = _cams(bad)
    cams["views"][1]["K"][0][2] = float("nan")
    (bad / "cameras.json").write_text(json.dumps(cams))
    out = tmp_path / "out"
    _fails(["reconstruct", bad, out], "cameras.json", "views[1].K", "finite", out=out)


def test_rotation_not_orthonormal(bad, tmp_path):
    cams = _cams(bad)
    cams["views"][0]["R"][0][0] *= 1.5
    (bad / "cameras.json").write_text(json.dumps(cams))
    _fails(["reconstruct", bad, tmp_path / "out"], "cameras.json", "views[0].R", "rotation")


def test_missing_camera_field(bad, tmp_path):
    cams = _cams(bad)
    del cams["views"][4]["t"]
    (bad / "cameras.json").write_text(json.dumps(cams))
    _fails(["reconstruct", bad, tmp_path / "out"], "cameras.json", "views[4].t", "required")


def test_empty_silhouette(bad, tmp_path):
    shutil.copy(bad / "backgrounds" / "view_05.png", bad / "images" / "view_05.png")
    out = tmp_path / "out"
    _fails(["reconstruct", bad, out, "--resolution", "32"], "view_05.png", "silhouette", out=out)


def test_spec_with_unknown_field(tmp_path):
    spec = yaml.safe_load(WOLF_SPEC.read_text())
    spec["subject"]["colour"] = [1, 2, 3]
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    _fails(["render", p, out], "bad.yaml", "subject.colour", "unknown field", out=out)


def test_spec_with_unknown_bone(tmp_path):
    spec = yaml.safe_load(WOLF_SPEC.read_text())
    spec["subject"]["pose"]["elbow.L"] = [0, 0, 10]
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(spec))
    _fails(["render", p, tmp_path / "out"], "bad.yaml", "subject.pose.elbow.L")


def test_absurd_resolution(bad, tmp_path):
    _fails(["reconstruct", bad, tmp_path / "out", "--resolution", "4096"], "--resolution")


def test_dataset_yaml_missing_views(bad, tmp_path):
    meta = yaml.safe_load((bad / "dataset.yaml").read_text())
    del meta["views"]
    (bad / "dataset.yaml").write_text(yaml.safe_dump(meta))
    _fails(["reconstruct", bad, tmp_path / "out"], "dataset.yaml", "views", "required")


def test_config_unknown_field(tmp_path):
    cfg = yaml.safe_load(open(WOLF_SPEC.parents[1] / "config" / "config.yaml"))
    cfg["resolution"] = 64
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(cfg))
    _fails(["validate-config", p], "c.yaml", "resolution", "unknown field")


def test_good_input_writes_the_run_folder(wolf, tmp_path):
    out = tmp_path / "run"
    rc, _, err = run_cli("reconstruct", wolf, out, "--resolution", "48", "--views", "4")
    assert rc == 0, err
    for f in ("hull.npz", "hull_mesh.ply", "cameras.json", "metrics.json", "masks/view_00.png"):
        assert (out / f).is_file(), f
    m = json.loads((out / "metrics.json").read_text())
    assert 0.5 < m["hull_iou"] <= 1.0
    assert set(m["timings_s"]) >= {"segment", "visual_hull", "evaluate"}
    with np.load(out / "hull.npz") as z:
        assert z["occupancy"].ndim == 3 and z["origin"].shape == (3,) and float(z["voxel_size"]) > 0
    assert not list(out.glob(".*tmp*"))

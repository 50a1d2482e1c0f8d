"""Captured-style datasets: no cameras.json, a rough turntable calibration, the pipeline unchanged."""

import json

import numpy as np
import pytest
import yaml
from conftest import REPO, run_cli

from avatar_steps import calibrate, io, population, synthetic

SPECS = REPO / "datasets_synthetic"


@pytest.fixture(scope="module")
def roberto(tmp_path_factory):
    out = tmp_path_factory.mktemp("cap") / "roberto"
    rc, _, err = run_cli("render", SPECS / "roberto.yaml", out)
    assert rc == 0, err
    return out


def test_a_capture_gives_only_the_turntable(roberto):
    meta = yaml.safe_load((roberto / "dataset.yaml").read_text())
    assert meta["kind"] == "captured" and not (roberto / "cameras.json").exists()
    tt = meta["turntable"]
    assert {"distance_m", "camera_height_m", "subject_height_m", "angles_deg"} <= set(tt) and "focal_px" not in tt
    assert (roberto / "gt" / "cameras.json").is_file()
    assert sorted(p.suffix for p in (roberto / "images").iterdir()) == [".jpg"] * 4
    # The plate is not the shot's background: exposure differs, the shadow is only in the shot.
    img = io.read_image(roberto / "images" / "view_00.jpg").astype(float)
    plate = io.read_image(roberto / "backgrounds" / "view_00.jpg").astype(float)
    m = io.read_mask(roberto / "gt" / "masks" / "view_00.png")
    ratio = np.median(plate[~m].mean(1) / np.maximum(img[~m].mean(1), 1))
    assert 1.01 < ratio < 1.2


def test_rough_calibration(roberto, tmp_path):
    seg = tmp_path / "seg"
    assert run_cli("segment", roberto, seg)[0] == 0
    rc, _, err = run_cli("calibrate", roberto, seg)
    assert rc == 0, err
    info = json.loads((seg / "calibration.json").read_text())
    truth = io.read_cameras(roberto / "gt" / "cameras.json")
    assert info["focal_source"] == "from the subject's height in pixels"
    assert abs(info["focal_px"] - truth[0].K[0, 0]) / truth[0].K[0, 0] < 0.06
    assert info["error"]["reprojection_px_rms_mean"] < 10
    assert info["error"]["rotation_deg_max"] < 5


def test_focal_from_height_on_exact_silhouettes():
    """With true silhouettes of a known subject, the estimate recovers the focal length."""
    spec = yaml.safe_load((SPECS / "wolf.yaml").read_text())
    spec["cameras"]["target_height_m"] = 0.8
    ds = synthetic.render_spec(synthetic.parse_spec(spec, "w"))
    head = ds.body.vertices[:, 1].max()
    angles = [a * 45.0 for a in range(8)]
    f = calibrate.focal_from_height(ds.masks, angles, 3.2, 1.0, head, 256, 512)
    assert abs(f - 620) / 620 < 0.05


@pytest.mark.slow
def test_pipeline_on_roberto(roberto, tmp_path):
    run = tmp_path / "run"
    for step in (
        ("reconstruct", roberto, run, "--resolution", "64", "--margin", "2", "--no-avatar"),
        ("align", run),
        ("render-reference", run),
        ("divide", run),
        ("displace", run),
        ("fit", run),
        ("color", roberto, run),
        ("evaluate", roberto, run),
    ):
        rc, _, err = run_cli(*step)
        assert rc == 0, (step, err)
    m = json.loads((run / "metrics.json").read_text())
    assert m["mpjpe_m"] <= 0.08, m["mpjpe_m"]
    assert m["surface_mean_m"] <= 0.025, m["surface_mean_m"]
    assert "calibration_reprojection_px" in m


def test_population_members():
    data = yaml.safe_load((SPECS / "population.yaml").read_text())
    a = population.population_member(data, 3, "p")
    b = population.population_member(data, 3, "p")
    c = population.population_member(data, 4, "p")
    assert a == b and a != c and a["name"] == "pop_03"
    spec = synthetic.parse_spec(a, "p")
    assert len(spec.cameras) == 16
    lo, hi = data["population"]["ranges"]["shape"]["gender"]
    assert lo <= a["subject"]["shape"]["gender"] <= hi
    rc, _, err = run_cli("render", SPECS / "population.yaml", "/nonexistent/x")
    assert rc == 2 and "member" in err

"""The population spec: its widened draws, the fixed calibration/evaluation split, its cameras."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import REPO

from avatar_steps import population, synthetic
from avatar_steps.errors import InputError

SPEC = REPO / "datasets_synthetic" / "population.yaml"


@pytest.fixture(scope="module")
def data():
    return yaml.safe_load(SPEC.read_text())


@pytest.fixture(scope="module")
def members(data):
    return [population.population_member(data, m, SPEC) for m in range(100)]


def test_split_is_fixed_by_parity(data):
    assert [population.member_split(data, m) for m in range(4)] == ["calibration", "evaluation"] * 2
    none = {"population": {**data["population"], "split": "none"}}
    assert {population.member_split(none, m) for m in range(10)} == {"evaluation"}


def test_members_are_valid_specs_and_reproducible(data, members):
    assert population.population_member(data, 17, SPEC) == members[17]
    for spec in members[:12]:
        s = synthetic.parse_spec(spec, SPEC)  # validated against synthetic.schema.yaml
        assert len(s.cameras) == 16
    assert len({m["name"] for m in members}) == 100


def test_draws_span_the_ranges(data, members):
    poses = [m["subject"]["pose"] for m in members]
    arms = [abs(p["upperarm01.L"][2]) for p in poses if "lowerarm01.L" in p and p["upperarm01.L"][2] != 18.5]
    assert min(arms) < 5 and max(arms) > 60  # against the torso to above the shoulder
    knees = [p.get(f"lowerleg01.{s}", [0])[0] for p in poses for s in "LR"]
    assert 30 < max(knees) <= 40
    swings = [p[f"upperleg01.{s}"][0] for p in poses for s in "LR"]
    assert min(swings) < -15 and max(swings) > 15  # forwards and back
    on_hips = sum(p["lowerarm01.L"] == [60.0, 0.0, -99.0] for p in poses)
    assert 3 <= on_hips <= 20
    yaws = [m["subject"]["yaw_deg"] for m in members]
    assert min(yaws) < -150 and max(yaws) > 150
    turns = [p.get("spine02", [0, 0, 0])[1] * 2 for p in poses]
    assert max(np.abs(turns)) > 20 and max(np.abs(turns)) <= 30
    clothed = sum("garments" in m["subject"] for m in members)
    assert 35 <= clothed <= 65


def test_cameras_are_jittered_and_framed(data, members):
    base = data["population"]["base"]
    sizes = {tuple(m["image"].values()) for m in members}
    assert sizes == {(256, 512), (240, 480), (320, 640)}
    for m in members[:30]:
        c = m["cameras"]
        ring = np.arange(16) * 22.5
        off = np.asarray(c["angles_deg"]) - ring
        assert np.all(np.abs(off) <= 10.0) and np.abs(off).max() > 2.0
        assert 0.8 <= c["height_m"] <= 1.6 and 450 <= c["focal_px"] <= 900
        # The subject fills the frame as in base: distance / focal * image height is kept.
        kept = c["distance_m"] / c["focal_px"] * m["image"]["height"]
        want = base["cameras"]["distance_m"] / base["cameras"]["focal_px"] * base["image"]["height"]
        assert kept == pytest.approx(want, rel=1e-9)


def test_bad_split_is_refused(data):
    bad = {"population": {**data["population"], "split": "halves"}}
    with pytest.raises(InputError, match="split"):
        population.population_member(bad, 0, SPEC)


def test_population_spread_table(tmp_path):
    """summary.md gets, per population and setting, the share that got an avatar, medians and 90th
    percentiles, the skeletons with swapped sides and every refusal with its reason."""
    from avatar_steps import aggregate

    rows = []
    for k in range(10):
        m = {"mpjpe_m": 0.01 * (k + 1), "fit_mpjpe_m": 0.005, "fit_surface_mean_m": 0.002, "swapped_limbs": []}
        if k == 3:
            m = {"failed": "skeleton.legs: two legs", "failed_stage": "fit_skeleton"}
        if k == 5:
            m["swapped_limbs"] = ["arm"]
        rows.append(aggregate.row_of(f"pop_{k:02d}", 8, 128, m))
    rows.append(aggregate.row_of("wolf", 8, 128, {"mpjpe_m": 0.02}))
    aggregate.write_table(rows, tmp_path / "s.csv", tmp_path / "s.md")
    text = (tmp_path / "s.md").read_text()
    line = next(x for x in text.splitlines() if x.startswith("| 8 | 128 | 10 |"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[3] == "9/10 (90 %)"
    ok = [0.01 * (k + 1) * 100 for k in range(10) if k != 3]
    assert cells[4] == f"{np.median(ok):.3g} / {np.percentile(ok, 90):.3g}"
    assert cells[-1] == "pop_05 (arm)"
    assert "- pop_03, 8 views, 128^3: skeleton.legs: two legs" in text
    assert "## Population pop" in text and "Population wolf" not in text

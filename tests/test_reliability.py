"""Reliability: determinism, interruption and resumption, and property-based fuzzing."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO, WOLF_SPEC, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avatar_steps import io, moments
from avatar_steps.dataset import Dataset
from avatar_steps.errors import InputError

SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def _strip(d):
    d = dict(d)
    d.pop("elapsed_s", None)
    d.pop("timings_s", None)
    return d


def _run_files(run):
    out = {}
    for p in sorted(run.rglob("*")):
        # Not the hidden sibling an atomic write renames into place (".hull.tmp<pid>.npz"): a job
        # killed mid-write leaves it behind, beside the output its rerun writes anew.
        if p.is_file() and p.suffix in (".png", ".npz") and "figures" not in p.parts and not p.name.startswith("."):
            out[str(p.relative_to(run))] = p.read_bytes()
    for name in ("skeleton.json", "slices.json"):
        if (run / name).is_file():
            out[name] = _strip(json.loads((run / name).read_text()))
    return out


def test_two_runs_are_identical(wolf, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        rc, _, err = run_cli("reconstruct", wolf, out, "--resolution", "64")
        assert rc == 0, err
    fa, fb = _run_files(a), _run_files(b)
    assert {"hull.npz", "skeleton.json", "slices.json", "masks/view_00.png"} <= set(fa)
    assert fa.keys() == fb.keys()
    for k in fa:
        assert fa[k] == fb[k], k  # masks and hull byte for byte, skeleton and slices exactly
    ma, mb = (_strip(json.loads((d / "metrics.json").read_text())) for d in (a, b))
    for k, v in ma.items():
        if isinstance(v, float):
            assert abs(v - mb[k]) <= 1e-9, k


@pytest.mark.slow
def test_killed_sweep_resumes_to_the_same_results(tmp_path):
    def config(name):
        cfg = tmp_path / f"{name}.yaml"
        cfg.write_text(
            yaml.safe_dump(
                {
                    "datasets": [{"name": "wolf", "spec": str(WOLF_SPEC)}],
                    "views": [4, 8],
                    "resolutions": [48],
                    "results": str(tmp_path / name),
                }
            )
        )
        return cfg

    base = [SNAKEMAKE, "--cores", "2", "--directory", str(REPO)]
    whole = subprocess.run(base + ["--configfile", str(config("whole"))], capture_output=True, text=True, cwd=REPO)
    assert whole.returncode == 0, whole.stdout[-2000:]
    cfg = config("killed")
    p = subprocess.Popen(
        base + ["--configfile", str(cfg)],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    hull = tmp_path / "killed" / "wolf" / "v4_r48" / "hull.npz"
    t0 = time.time()
    while not hull.exists() and time.time() - t0 < 120:
        time.sleep(0.2)
    time.sleep(1.0)  # now in the middle of the pose and reference stages
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    assert not (tmp_path / "killed" / "summary.csv").exists(), "killed too late to test anything"
    # A killed Snakemake leaves its lock: unlock, then rerun what was incomplete (README).
    unlock = subprocess.run(base + ["--configfile", str(cfg), "--unlock"], capture_output=True, text=True, cwd=REPO)
    assert unlock.returncode == 0, unlock.stdout[-2000:]
    again = subprocess.run(
        base + ["--configfile", str(cfg), "--rerun-incomplete"], capture_output=True, text=True, cwd=REPO
    )
    assert again.returncode == 0, again.stdout[-2000:]
    for run in ("v4_r48", "v8_r48"):
        a = _run_files(tmp_path / "whole" / "wolf" / run)
        b = _run_files(tmp_path / "killed" / "wolf" / run)
        assert a.keys() == b.keys()
        for k in a:
            assert a[k] == b[k], (run, k)
        ma = _strip(json.loads((tmp_path / "whole" / "wolf" / run / "metrics.json").read_text()))
        mb = _strip(json.loads((tmp_path / "killed" / "wolf" / run / "metrics.json").read_text()))
        for k, v in ma.items():
            if isinstance(v, float):
                assert abs(v - mb[k]) <= 1e-9, k


# ---------------------------------------------------------------- fuzzing the parsers
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10**6) | st.floats(allow_nan=True) | st.text(max_size=8),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c, max_size=4),
    max_leaves=20,
)
camera_like = st.fixed_dictionaries(
    {
        "id": st.one_of(st.text(max_size=6), st.integers()),
        "width": st.one_of(st.integers(-5, 5000), st.floats(), st.text(max_size=3)),
        "height": st.integers(-5, 5000),
        "K": st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=4), max_size=4),
        "R": st.lists(st.lists(st.floats(-2, 2), min_size=3, max_size=3), min_size=3, max_size=3),
        "t": st.lists(st.floats(allow_nan=True), max_size=4),
    }
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(json_values, st.fixed_dictionaries({"views": st.lists(camera_like, max_size=3)})))
def test_cameras_json_never_crashes(tmp_path, data):
    p = tmp_path / "cameras.json"
    p.write_text(json.dumps(data))
    try:
        cams = io.read_cameras(p)
    except InputError as e:
        assert str(e).startswith(str(p)) and "\n" not in str(e)
    else:
        for c in cams:
            assert np.allclose(c.R @ c.R.T, np.eye(3), atol=1e-4) and np.all(np.isfinite(c.K))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(json_values, st.fixed_dictionaries({"name": json_values, "views": json_values})), st.booleans())
def test_dataset_yaml_never_crashes(tmp_path, data, broken):
    d = tmp_path / "ds"
    d.mkdir(exist_ok=True)
    text = yaml.safe_dump(data) if not broken else "name: [x\n  views: {"
    (d / "dataset.yaml").write_text(text)
    try:
        Dataset(d)
    except InputError as e:
        assert "dataset.yaml" in str(e) and "\n" not in str(e)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(st.booleans(), min_size=12, max_size=12), min_size=10, max_size=10))
def test_moments_invariants(rows):
    m = np.array(rows, bool)
    if not m.any():
        return
    d = moments.blob_moments(m)
    f = moments.label_moments(m.astype(int), 1)
    assert d.area == m.sum()
    assert d.alpha >= d.beta >= 0 and 0 <= d.eccentricity <= 1
    ys, xs = np.nonzero(m)
    assert xs.min() <= d.centroid[0] <= xs.max() and ys.min() <= d.centroid[1] <= ys.max()
    assert abs(f["alpha"][0] - d.alpha) <= 1e-9 * max(1, d.alpha)
    # Moments rotate with the blob: a transposed blob swaps mu20 and mu02.
    t = moments.blob_moments(m.T)
    assert abs(t.mu20 - d.mu02) <= 1e-9 * max(1, d.mu02) and abs(t.alpha - d.alpha) <= 1e-9 * max(1, d.alpha)


@pytest.fixture(scope="module")
def wolf64(wolf_views):
    from avatar_steps import hull, skeleton, slicing

    cams, masks, _ = wolf_views
    h = hull.visual_hull(cams, masks, 96)
    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    return cams, masks, skeleton.fit_skeleton(h.occupancy, h.grid, sl)


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.floats(0, 360), st.floats(-2, 2), st.floats(-2, 2))
def test_a_rigid_motion_moves_the_skeleton_alike(wolf64, theta, dx, dz):
    """World turned about the vertical and moved, cameras alike: the skeleton follows."""
    from scipy.spatial.transform import Rotation

    from avatar_steps import hull, skeleton, slicing
    from avatar_steps.cameras import Camera

    cams, masks, sk = wolf64
    Q = Rotation.from_euler("y", theta, degrees=True).as_matrix()
    c = np.array([dx, 0.0, dz])
    moved = [Camera(k.id, k.width, k.height, k.K, k.R @ Q.T, k.t - k.R @ Q.T @ c) for k in cams]
    h = hull.visual_hull(moved, masks, 96)
    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    sk2 = skeleton.fit_skeleton(h.occupancy, h.grid, sl)
    expect = {k: Q @ np.asarray(v) + c for k, v in sk.joints.items()}
    err = skeleton.joint_errors(sk2.joints, expect)
    assert np.mean(list(err.values())) < 0.03, err
    assert max(err.values()) < 0.08, err


def test_json_outputs_are_strict_json(tmp_path):
    """A search hypothesis whose fit failed has an infinite cost; Python's json would write it as
    `Infinity`, which strict readers (JavaScript's JSON.parse, jq) refuse: it is written as null."""
    p = tmp_path / "skeleton.json"
    io.write_json(p, {"cost": float("inf"), "rms": np.float64("nan"), "ok": [1.5, np.float32(2.0)]})
    data = json.loads(p.read_text(), parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert data == {"cost": None, "rms": None, "ok": [1.5, 2.0]}

"""Both surfaces measured: the hull's own surface (the baseline), and the fitted body before the
free-form layer (avatar_body.ply) against gt/body.ply where a dataset has one."""

import json
import shutil

import numpy as np
import pytest
from conftest import run_cli

from avatar_steps import aggregate, evaluate, io


@pytest.fixture(scope="module")
def clothed(wolf, tmp_path_factory):
    """wolf with gt/body.ply = gt/mesh.ply (a "clothed" subject whose clothes are its skin),
    reconstructed at 64^3 from its 8 views."""
    root = tmp_path_factory.mktemp("clothed")
    ds = root / "wolf"
    shutil.copytree(wolf, ds)
    shutil.copy(ds / "gt" / "mesh.ply", ds / "gt" / "body.ply")
    run = root / "run"
    rc, _, err = run_cli("reconstruct", ds, run, "--resolution", "64")
    assert rc == 0, err
    return ds, run, json.loads((run / "metrics.json").read_text())


def test_body_is_the_fit_before_its_freeform_layer(clothed):
    _, run, _ = clothed
    BV, BF, BC, battrs = io.read_mesh(run / "avatar_body.ply")
    FV, FF, _, fattrs = io.read_mesh(run / "avatar_fit.ply")
    assert np.array_equal(BF, FF) and np.array_equal(battrs["part"], fattrs["part"])
    assert BC is not None and len(BV) == len(FV)
    d = np.linalg.norm(BV - FV, axis=1)
    # wolf, 8 views, 64^3: median 1.7 mm, 99th percentile 4.4 cm, max 5.0 cm (the fingers, pulled
    # into a hull of 2.8 cm voxels); the layer moves every vertex a little, none far.
    assert 0 < np.median(d) < 0.005 and d.max() < 0.06, (np.median(d), d.max())
    assert "avatar_body.ply" in json.loads((run / "run.json").read_text())["files"]


def test_the_fit_beats_the_hull(clothed):
    """wolf, 8 views, 64^3: the hull's own surface 6.1 mm mean, the fit's 0.78 mm."""
    _, _, m = clothed
    assert 0.004 < m["hull_surface_mean_m"] < 0.009, m["hull_surface_mean_m"]
    assert m["hull_surface_p95_m"] > m["hull_surface_mean_m"]
    assert m["surface_mean_m"] < 0.0015
    assert m["hull_surface_mean_m"] > 4 * m["surface_mean_m"]


def test_body_metrics_where_there_is_a_body(clothed):
    ds, run, m = clothed
    BV, BF, _, _ = io.read_mesh(run / "avatar_body.ply")
    gv, gf, _, _ = io.read_mesh(ds / "gt" / "mesh.ply")
    want = evaluate.surface_metrics(BV, BF, gv, gf)
    assert m["body_surface_mean_m"] == want["surface_mean_m"]
    assert m["body_surface_p95_m"] == want["surface_p95_m"]
    assert m["body_mpjpe_m"] == m["fit_mpjpe_m"] < 0.01
    # Before the free-form layer the body is a little farther from this truth (1.1 mm against 0.78).
    assert m["surface_mean_m"] < m["body_surface_mean_m"] < 0.002
    assert "gt/body.ply" in json.loads((run / "run.json").read_text())["inputs"]


def test_evaluate_and_fit_commands(clothed, wolf, tmp_path):
    """The workflow's commands: evaluate measures the hull alike and, without gt/body.ply, no
    body; fit writes the same avatar_body.ply as reconstruct."""
    _, run, m = clothed
    out = tmp_path / "metrics.json"
    rc, _, err = run_cli("evaluate", wolf, run, "--out", out)
    assert rc == 0, err
    e = json.loads(out.read_text())
    assert e["hull_surface_mean_m"] == m["hull_surface_mean_m"] and e["surface_mean_m"] == m["surface_mean_m"]
    assert not any(k.startswith("body_") for k in e)
    again = tmp_path / "run"
    shutil.copytree(run, again)
    (again / "avatar_body.ply").unlink()
    rc, _, err = run_cli("fit", again)
    assert rc == 0, err
    assert (again / "avatar_body.ply").read_bytes() == (run / "avatar_body.ply").read_bytes()
    assert (again / "avatar_fit.ply").read_bytes() == (run / "avatar_fit.ply").read_bytes()


def test_hull_mesh_clustered_above_the_cap(clothed, wolf):
    """A hull mesh over the cap is clustered first; its mean moves little (2 % at 3000 faces)."""
    _, run, m = clothed
    hv, hf, _, _ = io.read_mesh(run / "hull_mesh.ply")
    gv, gf, _, _ = io.read_mesh(wolf / "gt" / "mesh.ply")
    assert len(hf) < evaluate.HULL_MAX_FACES
    V, F = evaluate.cluster_vertices(hv, hf, 0.05)
    assert 0 < len(F) < len(hf) / 2 and F.max() < len(V)
    small = evaluate.hull_surface_metrics(hv, hf, gv, gf, max_faces=3000)
    assert abs(small["hull_surface_mean_m"] / m["hull_surface_mean_m"] - 1) < 0.05


def test_aggregate_columns(clothed, tmp_path):
    _, _, m = clothed
    rows = [aggregate.row_of("wolf", 8, 64, m)]
    aggregate.write_table(rows, tmp_path / "summary.csv", tmp_path / "summary.md")
    head = (tmp_path / "summary.md").read_text().splitlines()[0]
    assert "hull_surface_mean_m" in head and "body_surface_mean_m" in head
    aggregate.paper_table(rows, tmp_path / "paper_table.md")
    lines = (tmp_path / "paper_table.md").read_text().splitlines()
    cols = [c.strip() for c in lines[0].strip("|").split("|")]
    wolf = [c.strip() for c in lines[2].strip("|").split("|")]
    assert wolf[cols.index("surface mean (mm), visual hull")] == f"{m['hull_surface_mean_m'] * 1000:.3g}"
    assert wolf[cols.index("surface mean (mm), fit")] == f"{m['fit_surface_mean_m'] * 1000:.3g}"

"""Snakemake itself runs the workflow: render, segment, hull and evaluate, cached."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import REPO, WOLF_SPEC

SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def _wolf_config(tmp_path, resolutions, **extra):
    """A config file for the wolf spec at 4 (and 8) views; returns (config path, results folder)."""
    cfg = tmp_path / "config.yaml"
    res = tmp_path / "results"
    cfg.write_text(
        yaml.safe_dump(
            {
                "datasets": [{"name": "wolf", "spec": str(WOLF_SPEC)}],
                "views": extra.pop("views", [4, 8]),
                "resolutions": resolutions,
                "results": str(res),
                **extra,
            }
        )
    )
    return cfg, res


def _snakemake(cfg, *extra):
    return subprocess.run(
        [SNAKEMAKE, "--cores", "2", "--configfile", str(cfg), "--directory", str(REPO), *extra],
        capture_output=True,
        text=True,
        cwd=REPO,
    )


@pytest.mark.slow
def test_workflow_runs_and_caches(tmp_path):
    cfg, res = _wolf_config(tmp_path, [64])
    p = _snakemake(cfg)
    assert p.returncode == 0, p.stderr[-3000:]
    metrics = {v: json.loads((res / "wolf" / f"v{v}_r64" / "metrics.json").read_text()) for v in (4, 8)}
    # More views carve a tighter hull (the visual hull shrinks monotonically with views).
    assert metrics[8]["hull_voxels"] < metrics[4]["hull_voxels"]
    assert metrics[8]["hull_iou"] > 0.8
    assert metrics[8]["mpjpe_m"] < 0.05 and len(metrics[8]["joint_errors_m"]) == 14
    assert set(metrics[8]["timings_s"]) >= {"segment", "visual_hull", "slice_moments", "fit_skeleton", "evaluate"}
    for v in (4, 8):
        run = res / "wolf" / f"v{v}_r64"
        assert len(list((run / "masks").glob("*.png"))) == v
        for f in ("slices.json", "skeleton.json", "figures/hull_centroids.png", "figures/slice_ellipses.png"):
            assert (run / f).is_file(), f
        assert (res / "logs" / "visual_hull" / f"wolf_v{v}_r64.log").is_file()
        assert (res / "benchmarks" / "visual_hull" / f"wolf_v{v}_r64.tsv").is_file()
    # The aggregate table holds exactly the per-run metrics it was made from.
    import csv

    rows = {(r["dataset"], int(r["views"]), int(r["resolution"])): r for r in csv.DictReader(open(res / "summary.csv"))}
    assert set(rows) == {("wolf", 4, 64), ("wolf", 8, 64)}
    for v in (4, 8):
        r = rows[("wolf", v, 64)]
        for k in ("hull_iou", "mpjpe_m", "surface_mean_m", "silhouette_iou_mean"):
            assert float(r[k]) == pytest.approx(metrics[v][k], rel=1e-9), k
        assert float(r["time_total_s"]) == pytest.approx(sum(metrics[v]["timings_s"].values()), rel=1e-9)
    assert (res / "paper_table.md").read_text().count("|") > 20
    assert (res / "plots" / "against_views.png").is_file()
    # Everything is cached: a second run has nothing to do.
    q = _snakemake(cfg, "--dry-run")
    assert q.returncode == 0
    assert "Nothing to be done" in q.stdout + q.stderr


def test_config_schema_rejects_bad_config(tmp_path):
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"datasets": [{"name": "wolf"}], "views": [4], "resolutions": [32]}))
    p = _snakemake(cfg, "--dry-run")
    assert p.returncode != 0
    out = p.stdout + p.stderr
    assert "datasets[0]: exactly one of: spec or path" in out, out[-2000:]


@pytest.mark.slow
def test_sweep_keeps_going_past_a_refused_run(tmp_path):
    """From 2 views the skeleton refuses (no limb can be read from two silhouettes' cones); the
    sweep still ends with its table."""
    cfg, res = _wolf_config(tmp_path, [64], views=[2, 4], keep_failed=True)
    p = _snakemake(cfg)
    assert p.returncode == 0, p.stderr[-3000:]
    failed = json.loads((res / "wolf" / "v2_r64" / "metrics.json").read_text())
    assert failed["failed_stage"] == "skeleton" and "skeleton.views" in failed["failed"], failed
    assert 0 < failed["hull_iou"] < 1
    ok = json.loads((res / "wolf" / "v4_r64" / "metrics.json").read_text())
    assert "failed" not in ok and ok["mpjpe_m"] < 0.08
    import csv

    rows = list(csv.DictReader(open(res / "summary.csv")))
    assert len(rows) == 2 and any(r.get("failed") for r in rows)
    # The same sweep with each run's stages as one job (fuse): the same files, the same numbers.
    (tmp_path / "fused").mkdir()
    cfg2, res2 = _wolf_config(tmp_path / "fused", [64], views=[2, 4], keep_failed=True, fuse=True)
    p = _snakemake(cfg2)
    assert p.returncode == 0, p.stderr[-3000:]
    assert (res2 / "benchmarks" / "fused_run" / "wolf_v4_r64.tsv").is_file()
    assert not (res2 / "benchmarks" / "fit_body").exists()
    for v in (2, 4):
        a, b = res / "wolf" / f"v{v}_r64", res2 / "wolf" / f"v{v}_r64"
        files = sorted(f.relative_to(a) for f in a.rglob("*") if f.is_file())
        assert files == sorted(f.relative_to(b) for f in b.rglob("*") if f.is_file())
        for f in files:
            if f.suffix == ".json":
                fused = (b / f).read_text().replace(str(res2), str(res))  # paths named in errors
                assert _untimed(json.loads((a / f).read_text())) == _untimed(json.loads(fused)), f
            elif f.suffix in (".ply", ".npz", ".glb", ".obj", ".mtl") or f.parts[0] == "masks":
                assert (a / f).read_bytes() == (b / f).read_bytes(), f
    assert len(files) > 40  # the 4-view run: every stage's outputs and figures
    q = _snakemake(cfg2, "--dry-run")
    assert q.returncode == 0 and "Nothing to be done" in q.stdout + q.stderr


def _untimed(x):
    """A JSON value without its times (``timings_s``, ``elapsed_s``, any ``*_s``), which differ run to run."""
    if isinstance(x, dict):
        return {
            k: _untimed(v)
            for k, v in x.items()
            if not (k.endswith("_s") or any(w in k for w in ("time", "timing", "elapsed")))
        }
    if isinstance(x, list):
        return [_untimed(v) for v in x]
    return x

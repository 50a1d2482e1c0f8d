"""A real one-node SLURM (Debian's slurm-wlm and munge) runs a small sweep through Snakemake's
executor plugin; its results equal a local run's, metric for metric."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import REPO, WOLF_SPEC

CLUSTER = Path(__file__).parent / "cluster"
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


@pytest.fixture(scope="module")
def slurm():
    p = subprocess.run(["bash", str(CLUSTER / "start_slurm.sh")], capture_output=True, text=True)
    last = (p.stdout.strip().splitlines() or [""])[-1]
    if p.returncode == 3:
        pytest.skip(f"no SLURM on this machine: {last}")
    assert p.returncode == 0, p.stdout + p.stderr
    started = last.split(":", 1)[1].split() if last.startswith("STARTED:") else []
    yield
    subprocess.run(["bash", str(CLUSTER / "stop_slurm.sh"), *started])


def _config(tmp_path, name):
    cfg = tmp_path / f"{name}.yaml"
    res = tmp_path / name
    cfg.write_text(
        yaml.safe_dump(
            {
                "datasets": [{"name": "wolf", "spec": str(WOLF_SPEC)}],
                "views": [4, 8],
                "resolutions": [48, 64],
                "results": str(res),
            }
        )
    )
    return cfg, res


RUNS = [(v, r) for v in (4, 8) for r in (48, 64)]


def _targets(res):
    """The pose stage of each run: the hull (byte for byte), the slices and the skeleton."""
    return [str(res / "wolf" / f"v{v}_r{r}" / f) for v, r in RUNS for f in ("hull.npz", "skeleton.json")]


def _results(res):
    out = {}
    for v, r in RUNS:
        run = res / "wolf" / f"v{v}_r{r}"
        sk = json.loads((run / "skeleton.json").read_text())
        sk.pop("elapsed_s", None)
        sl = json.loads((run / "slices.json").read_text())
        sl.pop("elapsed_s", None)
        out[run.name] = {"hull": (run / "hull.npz").read_bytes(), "skeleton": sk, "slices": sl}
    return out


def _close(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12), path
    else:
        assert a == b, path


@pytest.mark.cluster
@pytest.mark.slow
def test_sweep_on_slurm_equals_local(slurm, tmp_path):
    cfg, res = _config(tmp_path, "slurm")
    logdir = tmp_path / "slurm_logs"
    p = subprocess.run(
        [
            SNAKEMAKE,
            *_targets(res),
            "--executor",
            "slurm",
            "--jobs",
            "8",
            "--configfile",
            str(cfg),
            "--directory",
            str(REPO),
            "--slurm-status-command",
            "squeue",
            "--slurm-no-account",
            "--slurm-logdir",
            str(logdir),
            "--slurm-keep-successful-logs",
            "--latency-wait",
            "30",
            "--seconds-between-status-checks",
            "2",
            "--slurm-init-seconds-before-status-checks",
            "2",
            "--default-resources",
            "slurm_partition=debug",
            "mem_mb=1000",
            "runtime=20",
        ],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=1500,
    )
    out = p.stdout + p.stderr
    assert p.returncode == 0, out[-4000:]
    ids = sorted(
        set(re.findall(r"SLURM jobid (\d+)", out))
        | set(re.findall(r"slurm_jobid=(\d+)", out))
        | set(re.findall(r"external jobid '?(\d+)", out))
    )
    print(f"SLURM job ids: {' '.join(ids)}")
    assert len(ids) >= 3 + 3 * len(RUNS), out[-3000:]  # render, segment, calibrate; hull, slices, skeleton
    assert any(logdir.rglob("*.log")), "no SLURM job logs"
    cfg_local, res_local = _config(tmp_path, "local")
    q = subprocess.run(
        [SNAKEMAKE, *_targets(res_local), "--cores", "2", "--configfile", str(cfg_local), "--directory", str(REPO)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert q.returncode == 0, q.stdout[-3000:]
    a, b = _results(res), _results(res_local)
    assert len(a) == 4
    for k in a:
        assert a[k]["hull"] == b[k]["hull"], k  # byte for byte
    _close(
        {k: {"skeleton": v["skeleton"], "slices": v["slices"]} for k, v in a.items()},
        {k: {"skeleton": v["skeleton"], "slices": v["slices"]} for k, v in b.items()},
    )


@pytest.mark.cluster
@pytest.mark.slow
def test_a_failing_job_fails_alone_on_slurm(slurm, tmp_path, wolf):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(wolf, bad)
    img = bad / "images" / "view_02.png"
    kept = img.read_bytes()
    img.unlink()
    res = tmp_path / "res"
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "datasets": [{"name": "good", "spec": str(WOLF_SPEC)}, {"name": "bad", "path": str(bad)}],
                "views": [4],
                "resolutions": [48],
                "results": str(res),
            }
        )
    )
    # Up to the hull (render, segment, calibrate, hull): enough for a failure to stop its own
    # chain and no other; each SLURM job costs about 14 s of submission and polling here.
    targets = [str(res / d / "v4_r48" / "hull.npz") for d in ("good", "bad")]
    cmd = [
        SNAKEMAKE,
        *targets,
        "--executor",
        "slurm",
        "--jobs",
        "8",
        "--configfile",
        str(cfg),
        "--directory",
        str(REPO),
        "--slurm-status-command",
        "squeue",
        "--slurm-no-account",
        "--keep-going",
        "--latency-wait",
        "30",
        "--seconds-between-status-checks",
        "2",
        "--slurm-init-seconds-before-status-checks",
        "2",
        "--default-resources",
        "slurm_partition=debug",
        "mem_mb=1000",
        "runtime=20",
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=900)
    assert p.returncode != 0
    assert (res / "good" / "v4_r48" / "hull.npz").is_file()  # the others finished
    assert not (res / "bad" / "silhouettes" / "masks").exists()  # nothing half-written
    log = (res / "logs" / "segment" / "bad.log").read_text()
    assert "view_02" in log and "image" in log
    img.write_bytes(kept)  # the fix
    q = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=900)
    out = q.stdout + q.stderr
    assert q.returncode == 0, out[-3000:]
    assert "render_dataset" not in out  # only what was missing ran
    assert (res / "bad" / "v4_r48" / "hull.npz").is_file()

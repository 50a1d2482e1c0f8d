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
    cfg.write_text(yaml.safe_dump({
        "datasets": [{"name": "wolf", "spec": str(WOLF_SPEC)}],
        "views": [4, 8], "resolutions": [48, 64], "results": str(res),
    }))
    return cfg, res


def _metrics(res):
    out = {}
    for p in sorted(res.glob("wolf/v*_r*/metrics.json")):
        m = json.loads(p.read_text())
        m.pop("timings_s", None)
        out[p.parent.name] = m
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
        [SNAKEMAKE, "--executor", "slurm", "--jobs", "8", "--configfile", str(cfg), "--directory", str(REPO),
         "--slurm-status-command", "squeue", "--slurm-no-account", "--slurm-logdir", str(logdir),
         "--slurm-keep-successful-logs", "--latency-wait", "30",
         "--default-resources", "slurm_partition=debug", "mem_mb=1000", "runtime=20"],
        capture_output=True, text=True, cwd=REPO, timeout=1500)
    out = p.stdout + p.stderr
    assert p.returncode == 0, out[-4000:]
    ids = sorted(set(re.findall(r"SLURM jobid (\d+)", out)) | set(re.findall(r"slurm_jobid=(\d+)", out))
                 | set(re.findall(r"external jobid '?(\d+)", out)))
    print(f"SLURM job ids: {' '.join(ids)}")
    assert len(ids) >= 10, out[-3000:]
    assert any(logdir.rglob("*.log")), "no SLURM job logs"
    cfg_local, res_local = _config(tmp_path, "local")
    q = subprocess.run([SNAKEMAKE, "--cores", "2", "--configfile", str(cfg_local), "--directory", str(REPO)],
                       capture_output=True, text=True, cwd=REPO)
    assert q.returncode == 0, q.stdout[-3000:]
    a, b = _metrics(res), _metrics(res_local)
    assert len(a) == 4
    _close(a, b)

"""Reconstruct a population's members one process each and tabulate the spread.

    python workflow/scripts/population_runs.py OUT [--views 8,4] [--resolution 128]
        [--spec datasets_synthetic/population.yaml] [--members 1,3,5 | --split evaluation]

Renders each member into OUT/datasets/<name> (unless there already), runs
``python -m avatar_steps reconstruct`` on it into OUT/<name>/v<views>_r<resolution> (the fit
method, no texture: the spread is of the shape and the pose), records a refusal's one line as
that run's ``metrics.json`` (``failed``), and ends with ``python -m avatar_steps aggregate OUT``:
``OUT/summary.md`` then gives, per setting, the share that got an avatar, the medians and 90th
percentiles, the swapped sides and every refusal. Several of these may share one OUT (a lock
file per member and per run). A lighter path than the workflow's
``config/population.yaml`` (one process per run instead of one per stage); the numbers are the
same pipeline's.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import json
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from avatar_steps import population  # noqa: E402


def cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "avatar_steps", *map(str, args)], capture_output=True, text=True)


def reconstruct(ds: Path, run: Path, views: str, resolution: int) -> None:
    """One run in its own process; a refusal's first error line becomes its metrics.json."""
    r = cli("reconstruct", ds, run, "--views", views, "--resolution", resolution, "--texture-size", 0)
    if not (run / "metrics.json").is_file():
        lines = [x for x in r.stderr.splitlines() if x.startswith("error")] or r.stderr.splitlines()[-1:]
        run.mkdir(parents=True, exist_ok=True)
        failed = {"failed": (lines or ["(no message)"])[0], "failed_stage": "reconstruct"}
        (run / "metrics.json").write_text(json.dumps(failed))


@contextlib.contextmanager
def locked(path: Path):
    """Hold ``path``'s lock file: two of these scripts on one OUT render and run each member once."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(f".{path.name}.queue"), "w") as lock:  # not .lock: reconstruct takes that one
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out")
    p.add_argument("--spec", default=str(REPO / "datasets_synthetic" / "population.yaml"))
    p.add_argument("--views", default="8,4")
    p.add_argument("--resolution", type=int, default=128)
    p.add_argument("--members", default=None, help="comma-separated member numbers")
    p.add_argument("--split", default="evaluation", choices=["evaluation", "calibration", "all"])
    a = p.parse_args()
    out = Path(a.out)
    data = yaml.safe_load(Path(a.spec).read_text())
    n = int(data["population"].get("count", 1))
    if a.members:
        members = [int(m) for m in a.members.split(",")]
    else:
        members = [m for m in range(n) if a.split == "all" or population.member_split(data, m) == a.split]
    name = data["population"].get("name", "pop")
    runs = []
    for m in members:
        ds = out / "datasets" / f"{name}_{m:02d}"
        with locked(ds):
            if not (ds / "dataset.yaml").is_file():
                r = cli("render", a.spec, ds, "--member", m)
                if r.returncode:
                    sys.exit(f"render of member {m} failed: {r.stderr.strip().splitlines()[-1:]}")
        for k in a.views.split(","):
            run = out / ds.name / f"v{k}_r{a.resolution}"
            with locked(run):
                if not (run / "metrics.json").is_file():
                    reconstruct(ds, run, k, a.resolution)
            mt = json.loads((run / "metrics.json").read_text())
            print(f"{ds.name} {k} views: {mt.get('failed') or 'avatar'}", file=sys.stderr, flush=True)
            runs.append(run / "metrics.json")
    r = cli("aggregate", out, *runs)
    sys.stderr.write(r.stderr)
    sys.exit(r.returncode)


if __name__ == "__main__":
    main()

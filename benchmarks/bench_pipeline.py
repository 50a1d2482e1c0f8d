"""Benchmark: the whole avatar (``reconstruct``), cold in a fresh process and warm in one, stage by stage.

On wolf (rendered, 8 views of 256x512) or on any dataset folder (``--dataset DIR``):

* **cold**: a fresh ``python -m avatar_steps reconstruct`` process, its wall time from start to
  exit: the imports (modules compiled once into ``__pycache__``, Python's default, even where
  the environment sets ``PYTHONDONTWRITEBYTECODE``), the body model's load (from the on-disk
  cache once a machine has it), the GL context, the work and the writing of the run folder; the evaluation is
  excluded: the process reads a copy of the dataset without ``gt/``, and the time of the metrics
  it still computes (the avatar's silhouette IoU and colour PSNR against the input views,
  ``timings_s.evaluate``) is subtracted (the wall time with them is printed too); the texture
  bake is off unless ``--texture-size`` asks for it. Median of ``--cold-runs`` processes, after
  one that fills the on-disk cache.
* **warm**: :func:`avatar_steps.pipeline.run_pipeline` (what ``reconstruct`` runs, without the
  files and the texture) repeated in this process after a first run: the median of
  ``--repeats`` runs, per stage, with the peak memory (tracemalloc, Python and NumPy allocations)
  of one more run.

    .venv/bin/python benchmarks/bench_pipeline.py [--dataset DIR] [--views K] [--resolution N]
        [--methods paper fit] [--repeats 5] [--cold-runs 3] [--texture-size 0]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def options(method: str, resolution: int = 128, views=None):
    """The reconstruct command's defaults (avatar_steps.pipeline.Options) with these settings."""
    from avatar_steps.pipeline import Options

    return Options(resolution=resolution, views=views, method=method)


def wolf(tmp: Path) -> Path:
    """The wolf spec rendered into ``tmp/wolf`` (the synthetic subject of the paper's Table 1)."""
    from avatar_steps import synthetic

    spec_path = REPO / "datasets_synthetic" / "wolf.yaml"
    spec = synthetic.parse_spec(yaml.safe_load(spec_path.read_text()), spec_path)
    synthetic.write_dataset(synthetic.render_spec(spec), spec, tmp / "wolf", spec_path)
    return tmp / "wolf"


def without_ground_truth(ds: Path, tmp: Path) -> Path:
    """A view of dataset ``ds`` without its ``gt/`` folder (links to everything else)."""
    out = tmp / f"{ds.name}_input"
    out.mkdir()
    for p in ds.iterdir():
        if p.name != "gt":
            (out / p.name).symlink_to(p.resolve())
    return out


def cold_runs(ds: Path, tmp: Path, method: str, args) -> tuple[list, dict]:
    """Wall times (s) of fresh ``reconstruct`` processes after one that fills the cache, and the
    stage timings (s) the last one wrote to its metrics.json."""
    cmd = [sys.executable, "-m", "avatar_steps", "reconstruct", str(ds), "", "--method", method]
    cmd += ["--resolution", str(args.resolution), "--texture-size", str(args.texture_size)]
    if args.views:
        cmd += ["--views", str(args.views)]
    walls, timings = [], {}
    # Python's default: modules compiled once into __pycache__ (an environment that turns it off,
    # as PYTHONDONTWRITEBYTECODE does, recompiles every module in every process: 0.1 to 0.2 s).
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    for i in range(args.cold_runs + 1):
        out = tmp / f"cold_{method}_{i}"
        cmd[5] = str(out)
        t = time.perf_counter()
        p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t
        if p.returncode:
            raise SystemExit(f"reconstruct failed ({p.returncode}): {p.stderr.strip()}")
        timings = json.loads((out / "metrics.json").read_text())["timings_s"]
        if i:  # the first fills the on-disk cache (once per machine)
            walls.append((wall, timings.get("evaluate", 0.0)))
    return walls, timings


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", help="a dataset folder (default: wolf, rendered)")
    ap.add_argument("--views", type=int, default=None, help="use K views taken evenly (default: all)")
    ap.add_argument("--resolution", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cold-runs", type=int, default=3)
    ap.add_argument("--texture-size", type=int, default=0, help="the cold runs' texture (0: none, as the warm runs)")
    ap.add_argument("--methods", nargs="+", default=["paper", "fit"])
    ap.add_argument("--out", default=str(HERE / "out" / "pipeline.csv"))
    args = ap.parse_args()
    t_import = time.perf_counter()
    from avatar_steps import pipeline
    from avatar_steps.dataset import Dataset

    t_import = time.perf_counter() - t_import
    tmp = Path(tempfile.mkdtemp(prefix="bench_pipeline_"))
    root = Path(args.dataset) if args.dataset else wolf(tmp)
    ds = Dataset(root)
    n_views = len(ds.view_ids) if args.views is None else args.views
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {load:.2f}; "
        f"{ds.name}, {n_views} views, {args.resolution}^3; avatar_steps imported in {t_import:.2f} s"
    )
    rows = []
    inputs = without_ground_truth(root, tmp) if args.cold_runs else None
    for method in args.methods:
        opts = options(method, args.resolution, args.views)
        t = time.perf_counter()
        pipeline.run_pipeline(ds, opts)
        first = time.perf_counter() - t
        runs = []
        for _ in range(args.repeats):
            t = time.perf_counter()
            rec = pipeline.run_pipeline(ds, opts)
            runs.append((time.perf_counter() - t, rec.timings))
        tracemalloc.start()
        pipeline.run_pipeline(ds, opts)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        total = float(np.median([r[0] for r in runs]))
        stages = {k: float(np.median([r[1].get(k, 0.0) for r in runs])) for k in runs[0][1]}
        walls, cold_t = cold_runs(inputs, tmp, method, args) if args.cold_runs else ([], {})
        cold = float(np.median([w for w, _ in walls])) if walls else float("nan")
        # The metrics a run without ground truth still computes (the avatar's silhouette IoU
        # and colour PSNR against the input views) are evaluation: their time is left out.
        cold_work = float(np.median([w - e for w, e in walls])) if walls else float("nan")
        print(
            f"\n{method}: whole avatar {total * 1000:.0f} ms warm (median of {args.repeats} runs in one process; "
            f"its first run {first:.2f} s); peak traced memory {peak / 2**20:.0f} MiB"
        )
        if walls:
            work = sum(v for k, v in cold_t.items() if k not in ("evaluate", "write"))
            print(
                f"  cold reconstruct process {cold_work:.2f} s without its evaluation (median of {len(walls)}: "
                f"{', '.join(f'{w - e:.2f}' for w, e in walls)}; texture size {args.texture_size}; with the "
                f"image metrics {cold:.2f} s), of which the stages {work:.2f} s, writing "
                f"{cold_t.get('write', 0.0):.2f} s and the rest (imports, loads, the input check) "
                f"{cold_work - work - cold_t.get('write', 0.0):.2f} s"
            )
        for k, v in stages.items():
            print(f"  {k:18s} {v * 1000:8.1f} ms   cold process: {cold_t.get(k, float('nan')) * 1000:8.1f} ms")
            rows.append({"method": method, "stage": k, "median_s": v})
        rows += [
            {"method": method, "stage": "total", "median_s": total},
            {"method": method, "stage": "first_run_in_process", "median_s": first},
            {"method": method, "stage": "cold_process", "median_s": cold_work},
            {"method": method, "stage": "cold_process_with_image_metrics", "median_s": cold},
            {"method": method, "stage": "peak_traced_mib", "median_s": peak / 2**20},
        ]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["method", "stage", "median_s"])
        w.writeheader()
        w.writerows(rows)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()

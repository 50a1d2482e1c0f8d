"""Benchmark: the whole avatar in one process (``reconstruct``), stage by stage.

wolf, 8 views of 256x512, 128^3: segmentation, calibration, hull, pose, the aligned
reference, the avatar's shape (the paper's mapping, or the fit), colour and the glTF
assembly; files and the evaluation against ground truth are not part of the work. The
first run in the process pays the imports, the body model's load and the GL context
(reported as "cold"); the figure is the median of the warm runs after it, with the
peak memory (tracemalloc, Python and NumPy allocations) of one warm run.

    .venv/bin/python benchmarks/bench_pipeline.py [--repeats 5] [--methods paper fit]
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent


def options(method: str, resolution: int = 128, views=None):
    """The reconstruct command's defaults (avatar_steps.pipeline.Options) with these settings."""
    from avatar_steps.pipeline import Options

    return Options(resolution=resolution, views=views, method=method)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--methods", nargs="+", default=["paper", "fit"])
    ap.add_argument("--out", default=str(HERE / "out" / "pipeline.csv"))
    args = ap.parse_args()
    t_import = time.perf_counter()
    from avatar_steps import pipeline, synthetic
    from avatar_steps.dataset import Dataset

    t_import = time.perf_counter() - t_import
    tmp = Path(tempfile.mkdtemp(prefix="bench_pipeline_"))
    spec_path = HERE.parent / "datasets_synthetic" / "wolf.yaml"
    spec = synthetic.parse_spec(yaml.safe_load(spec_path.read_text()), spec_path)
    synthetic.write_dataset(synthetic.render_spec(spec), spec, tmp / "wolf", spec_path)
    ds = Dataset(tmp / "wolf")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; wolf, 8 views of "
        f"256x512, 128^3; avatar_steps imported in {t_import:.2f} s"
    )
    rows = []
    for method in args.methods:
        opts = options(method)
        t = time.perf_counter()
        pipeline.run_pipeline(ds, opts)
        cold = time.perf_counter() - t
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
        print(
            f"\n{method}: whole avatar {total * 1000:.0f} ms (median of {args.repeats} warm runs; cold first run "
            f"{cold:.2f} s with the model load and GL context); peak traced memory {peak / 2**20:.0f} MiB"
        )
        for k, v in stages.items():
            print(f"  {k:18s} {v * 1000:8.1f} ms")
            rows.append({"method": method, "stage": k, "median_s": v})
        rows += [
            {"method": method, "stage": "total", "median_s": total},
            {"method": method, "stage": "cold_first_run", "median_s": cold},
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

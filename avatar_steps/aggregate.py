"""Aggregation of many runs: one table, plots against resolution and view count, the paper's table.

Every scalar of each run's metrics.json becomes a column (``timings_s`` flattened as
``time_<stage>_s``); datasets named ``<population>_<NN>`` are grouped as the subjects of one
population, whose median and 10th-90th percentile band the plots show, and whose spread per
setting (the share that got an avatar, medians and 90th percentiles, every refusal with its
reason) :func:`population_spread` tabulates.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from avatar_steps.io import atomic_path

PAPER_TABLE = [  # the paper's Table 1
    ("Wolf", "wolf", "Synthetic", 8, "256x512", "64x64x64"),
    ("Roberto", "roberto", "Real", 4, "256x512", "64x64x64"),
    ("Miki", "miki", "Real", 4, "256x512", "128x128x128"),
]
PLOTTED = [
    ("surface_mean_m", "mean surface error (mm)", 1000.0),
    ("paper_surface_mean_m", "paper's method (mm)", 1000.0),
    ("mpjpe_m", "joint error MPJPE (cm)", 100.0),
    ("hull_iou", "hull IoU", 1.0),
    ("avatar", "share with an avatar", 1.0),
    ("time_total_s", "time of all stages (s)", 1.0),
]
# The spreads of a population per setting: (column, heading, scale to the unit shown).
SPREAD = [
    ("mpjpe_m", "MPJPE skeleton (cm)", 100.0),
    ("fit_mpjpe_m", "MPJPE fit (cm)", 100.0),
    ("fit_surface_mean_m", "surface fit (mm)", 1000.0),
    ("paper_surface_mean_m", "surface paper (mm)", 1000.0),
    ("hull_surface_mean_m", "surface hull (mm)", 1000.0),
]


def row_of(dataset: str, views: int, resolution: int, metrics: dict) -> dict:
    """One table row: the run's keys, then every scalar metric, then the stage times."""
    row = {"dataset": dataset, "population": population_of(dataset), "views": views, "resolution": resolution}
    row["avatar"] = 0.0 if "failed" in metrics else 1.0
    for k, v in metrics.items():
        if isinstance(v, list) and all(isinstance(x, str) for x in v):
            v = "+".join(v)  # a list of names (swapped_limbs): one cell
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            continue
        row[k] = v
    t = metrics.get("timings_s") or {}
    for stage, s in t.items():
        if isinstance(s, (int, float)):
            row[f"time_{stage}_s"] = s
    if t and "failed" not in metrics:  # a failed run's stages did not all run: no total
        row["time_total_s"] = float(sum(s for s in t.values() if isinstance(s, (int, float))))
    return row


def population_of(dataset: str) -> str:
    m = re.match(r"^(.*)_(\d+)$", dataset)
    return m.group(1) if m else dataset


def write_table(rows: list, csv_path, md_path) -> None:
    cols = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    with atomic_path(csv_path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)
    main = [
        c
        for c in (
            "dataset",
            "views",
            "resolution",
            "hull_iou",
            "mpjpe_m",
            "fit_mpjpe_m",
            "aligned_silhouette_iou_mean",
            "hull_surface_mean_m",
            "paper_surface_mean_m",
            "fit_surface_mean_m",
            "body_surface_mean_m",
            "method",
            "surface_mean_m",
            "surface_p95_m",
            "fscore_1cm",
            "silhouette_iou_mean",
            "input_psnr_subject_db",
            "heldout_psnr_subject_db",
            "time_total_s",
            "failed",
        )
        if c in cols
    ]
    lines = ["| " + " | ".join(main) + " |", "|" + "---|" * len(main)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(c, "")) for c in main) + " |")
    spread = population_spread(rows)
    if spread:
        lines += ["", *spread]
    with atomic_path(md_path) as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")


def population_spread(rows: list) -> list:
    """Markdown lines: per population of several subjects and per setting (views, resolution),
    the subjects run, the share that got an avatar, the median and 90th percentile of
    :data:`SPREAD`, the skeletons with a limb's sides swapped, then every refusal with its reason."""
    pops = sorted({r["population"] for r in rows if r["population"] != r["dataset"]})
    out = []
    for pop in pops:
        sel = [r for r in rows if r["population"] == pop]
        if len({r["dataset"] for r in sel}) < 2:
            continue
        head = ["views", "resolution", "subjects", "avatar"] + [f"{h} median / p90" for _, h, _ in SPREAD]
        out += [
            f"## Population {pop}",
            "",
            "| " + " | ".join(head + ["swapped sides"]) + " |",
            "|" + "---|" * (len(head) + 1),
        ]
        refused = []
        for v, n in sorted({(r["views"], r["resolution"]) for r in sel}):
            runs = [r for r in sel if (r["views"], r["resolution"]) == (v, n)]
            ok = [r for r in runs if not r.get("failed")]
            cells = [str(v), str(n), str(len(runs)), f"{len(ok)}/{len(runs)} ({100.0 * len(ok) / len(runs):.0f} %)"]
            for key, _, scale in SPREAD:
                x = np.array([float(r[key]) * scale for r in ok if r.get(key) not in (None, "")])
                cells.append(f"{np.median(x):.3g} / {np.percentile(x, 90):.3g}" if len(x) else "-")
            swapped = [f"{r['dataset']} ({r['swapped_limbs']})" for r in ok if r.get("swapped_limbs")]
            cells.append(", ".join(swapped) or "none")
            out.append("| " + " | ".join(cells) + " |")
            refused += [f"- {r['dataset']}, {v} views, {n}^3: {r['failed']}" for r in runs if r.get("failed")]
        out += ["", "Refused:" if refused else "Refused: none.", *refused, ""]
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v).replace("|", "/")


def paper_table(rows: list, path) -> None:
    """The paper's Table 1 reproduced, beside the numbers obtained here."""
    lines = [
        "| Model | Type | Images | Image size | Visual hull | hull IoU | MPJPE (cm) | surface mean (mm), visual "
        "hull | surface mean (mm), paper's method | surface mean (mm), fit | MPJPE fit (cm) | silhouette IoU | "
        "PSNR subject (dB) | time (s) |",
        "|" + "---|" * 14,
    ]
    for model, name, kind, views, size, hull in PAPER_TABLE:
        res = int(hull.split("x")[0])
        r = next((r for r in rows if r["dataset"] == name and r["views"] == views and r["resolution"] == res), None)
        if r is None:
            vals = ["not run"] * 9
        else:
            vals = [
                _num(r.get("hull_iou")),
                _num(r.get("mpjpe_m"), 100),
                _num(r.get("hull_surface_mean_m"), 1000),
                _num(r.get("paper_surface_mean_m"), 1000),
                _num(r.get("fit_surface_mean_m"), 1000),
                _num(r.get("fit_mpjpe_m"), 100),
                _num(r.get("silhouette_iou_mean")),
                _num(r.get("input_psnr_subject_db")),
                _num(r.get("time_total_s")),
            ]
            if r.get("failed"):
                vals[-1] += f" (failed: {r['failed'][:60]})"
        lines.append(f"| {model} | {kind} | {views} | {size} | {hull} | " + " | ".join(vals) + " |")
    with atomic_path(path) as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")


def _num(v, scale=1.0) -> str:
    return "-" if v in (None, "") else f"{float(v) * scale:.3g}"


def plots(rows: list, out_dir) -> list:
    """Metrics against resolution and against view count, per population (median line, 10th-90th
    percentile band); ``avatar`` is the share of subjects that got one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    for axis, label in (("resolution", "voxels along the box (N^3)"), ("views", "views")):
        fig, axes = plt.subplots(1, len(PLOTTED), figsize=(4 * len(PLOTTED), 3.4))
        for ax, (key, name, scale) in zip(axes, PLOTTED):
            pops = sorted({r["population"] for r in rows})
            for pop in pops:
                sel = [r for r in rows if r["population"] == pop and key in r]
                other = "views" if axis == "resolution" else "resolution"
                for o in sorted({r[other] for r in sel}):
                    pts = sorted({r[axis] for r in sel if r[other] == o})
                    if len(pts) < 2:
                        continue
                    vals = [[float(r[key]) * scale for r in sel if r[other] == o and r[axis] == p] for p in pts]
                    mid = np.array([np.median(v) for v in vals])
                    lo = np.array([np.percentile(v, 10) for v in vals])
                    hi = np.array([np.percentile(v, 90) for v in vals])
                    (line,) = ax.plot(pts, mid, marker="o", label=f"{pop}, {other} {o}")
                    if any(len(v) > 1 for v in vals):
                        ax.fill_between(pts, lo, hi, alpha=0.2, color=line.get_color())
            ax.set_xlabel(label)
            ax.set_title(name, fontsize=10)
            if axis == "resolution":
                ax.set_xscale("log", base=2)
            ax.grid(alpha=0.3)
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="lower center", ncol=min(4, len(labels)), fontsize=8)
        fig.tight_layout(rect=(0, 0.12 if handles else 0, 1, 1))
        p = Path(out_dir) / f"against_{axis}.png"
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=150)
        plt.close(fig)
        out.append(p)
    return out

"""Benchmark: the visual hull (the octree, the paper's plane sweeps and peers) and the later stages.

Hull: the same cubic 2 m box for every method, 64 to 512 voxels a side, from the wolf spec's
8 views of 256x512; then 4, 8 and 16 views (the spec's ``cameras.count`` changed) and images of
256x512, 512x1024 and 1024x2048 (image size and focal length scaled together), each re-rendered
and segmented. Every figure is the median of repeated runs after a warm-up (more repeats for the
fast ones: the machine is shared and noisy); a method whose warm-up alone takes more than
``--slow`` seconds is timed by that single run (marked "1 run"). Peak memory is tracemalloc's peak
over one more run: Python and NumPy allocations (OpenCV returns NumPy arrays), not the C++ heaps
of Open3D or the GL driver. Open3D's own (C++) allocations are not traced. Peers are printed as ratios to the octree. Above
256^3, peers that would take more than about 10 s a run (8 x their time at the size before) are
skipped, and the output says so. The ratio to Open3D that the targets quote is measured once
more with the two run in turns (one Open3D run, then 5 octree runs of warm-up and 40 timed, 15 times), so that the drift
of a shared machine between the two medians cannot tip it.

Then the later stages as before: pose (slicing, skeleton) at 128^3, one view of the aligned
reference, divide and displace, silhouette refinement, colour.

Writes benchmarks/out/hull.csv (resolution), hull_views.csv, hull_images.csv, stages.csv and
benchmarks/out/hull_scaling.png (time against resolution, views and image size, log-log, with
the least-squares growth exponents in the legends).

    .venv/bin/python benchmarks/bench_hull.py [--sizes 64 128 256 512] [--views 4 8 16] [--quick]

On a dataset folder of one's own (cold: fresh processes, imports and segmentation included; warm:
the hull stage repeated in one process), writing benchmarks/out/hull_dataset.csv:

    .venv/bin/python benchmarks/bench_hull.py --dataset DIR [--views K] [--resolution N]
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import time
import tracemalloc
from pathlib import Path

import numpy as np
import yaml

from avatar_steps import hull, synthetic
from avatar_steps.silhouette import segment

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"
SPEC = HERE.parent / "datasets_synthetic" / "wolf.yaml"
SKIP_ABOVE_S = 10.0  # peers estimated slower than this at a size are skipped there


# ---------------------------------------------------------------- measuring
class Timing:
    def __init__(self, median_s, repeats, peak_mib, result=None, note=""):
        self.median_s, self.repeats, self.peak_mib, self.result, self.note = median_s, repeats, peak_mib, result, note


def measure(fn, budget_s: float, max_repeats: int, slow_s: float, memory: bool = True, warm_s: float = 0.3) -> Timing:
    """Median of repeated runs after a warm-up, and tracemalloc's peak over one more run.

    The warm-up is one run, repeated until ``warm_s`` seconds have passed: a fast method's
    first few hundred milliseconds here run up to 1.5 times slower (caches, the core's state
    after whatever ran before)."""
    t = time.perf_counter()
    result = fn()
    warm = time.perf_counter() - t
    if warm > slow_s:
        return Timing(warm, 1, float("nan"), result, "1 run")
    while time.perf_counter() - t < warm_s:
        fn()
    n = int(np.clip(budget_s / max(warm, 1e-6), min(5, max_repeats), max_repeats))
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    peak = float("nan")
    if memory:
        tracemalloc.start()
        fn()
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    return Timing(float(np.median(ts)), n, peak, result)


def exponent(xs, ts) -> float:
    """Least-squares slope of log t against log x."""
    xs, ts = np.asarray(xs, float), np.asarray(ts, float)
    ok = np.isfinite(ts) & (ts > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(xs[ok]), np.log(ts[ok]), 1)[0])


# ---------------------------------------------------------------- data
def render(views: int = 8, width: int = 256, height: int = 512):
    """The wolf spec re-rendered with ``views`` cameras and images of ``width`` x ``height``
    (focal length scaled with the width); cameras and segmented masks."""
    d = yaml.safe_load(SPEC.read_text())
    d["cameras"]["count"] = views
    scale = width / d["image"]["width"]
    d["cameras"]["focal_px"] = d["cameras"]["focal_px"] * scale
    d["image"] = {**d["image"], "width": width, "height": height}
    ds = synthetic.render_spec(synthetic.parse_spec(d, SPEC))
    return ds, ds.cameras, [segment(i, b) for i, b in zip(ds.images, ds.backgrounds)]


def cube(n: int) -> hull.Grid:
    return hull.Grid(np.array([-1.0, -0.1, -1.0]), 2.0 / n, (n, n, n))


def numpy_projection(cams, masks, grid: hull.Grid, chunk: int = 1 << 21) -> np.ndarray:
    """Peer: project every voxel centre into every view (nearest pixel), plain NumPy.

    Elementwise (``u = P0 . X / P2 . X``), no BLAS: with ``Camera.project``'s matrix product
    OpenBLAS's spinning threads made this peer take 10 to 74 s at 256^3 on the shared machine.
    """
    xs, ys, zs = (grid.centers(a) for a in range(3))
    n = int(np.prod(grid.shape))
    out = np.empty(n, bool)
    for s in range(0, n, chunk):
        idx = np.arange(s, min(n, s + chunk))
        i, r = np.divmod(idx, grid.shape[1] * grid.shape[2])
        j, k = np.divmod(r, grid.shape[2])
        x, y, z = xs[i], ys[j], zs[k]
        inside = np.ones(len(idx), bool)
        for c, m in zip(cams, masks):
            P = c.P
            w = P[2, 0] * x + P[2, 1] * y + P[2, 2] * z + P[2, 3]
            u = np.floor((P[0, 0] * x + P[0, 1] * y + P[0, 2] * z + P[0, 3]) / w + 0.5).astype(np.int64)
            v = np.floor((P[1, 0] * x + P[1, 1] * y + P[1, 2] * z + P[1, 3]) / w + 0.5).astype(np.int64)
            ok = (u >= 0) & (v >= 0) & (u < c.width) & (v < c.height)
            hit = np.zeros(len(idx), bool)
            hit[ok] = m[v[ok], u[ok]]
            inside &= hit
        out[s : s + chunk] = inside
    return out.reshape(grid.shape)


def open3d_carve(cams, grid: hull.Grid, images):
    """Peer: Open3D's VoxelGrid.carve_silhouette over a dense grid (grid creation included)."""
    import open3d as o3d

    size = grid.voxel_size * np.array(grid.shape)
    vg = o3d.geometry.VoxelGrid.create_dense(grid.origin, np.zeros(3), grid.voxel_size, *size)
    for c, img in zip(cams, images):
        params = o3d.camera.PinholeCameraParameters()
        params.intrinsic = o3d.camera.PinholeCameraIntrinsic(
            c.width, c.height, c.K[0, 0], c.K[1, 1], c.K[0, 2], c.K[1, 2]
        )
        params.extrinsic = c.gl_view()
        vg.carve_silhouette(img, params, keep_voxels_outside_image=False)
    return vg


def methods(cams, masks, o3d_images):
    """name -> (label, fn(grid) -> result)."""
    V = len(cams)
    return {
        "octree": ("octree (coarse to fine)", lambda g: hull.carve_octree(cams, masks, g)),
        "cpu_sweep": ("CPU plane sweep (paper, OpenCV)", lambda g: hull.carve_cpu(cams, masks, g) >= V),
        "gl_sweep": ("moderngl plane sweep (llvmpipe)", lambda g: hull.carve_gl(cams, masks, g) >= V),
        "octree_conservative": ("octree, footprint test", lambda g: hull.carve_octree(cams, masks, g, True)),
        "conservative": (
            "footprint sweep (carve_conservative)",
            lambda g: hull.carve_conservative(cams, masks, g) >= V,
        ),
        "numpy_projection": ("NumPy: project every voxel", lambda g: numpy_projection(cams, masks, g)),
        "open3d_carve": ("Open3D VoxelGrid.carve_silhouette", lambda g: open3d_carve(cams, g, o3d_images)),
    }


# ---------------------------------------------------------------- the hull
def bench_resolution(args, cams, masks, o3d_images, rows):
    ms = methods(cams, masks, o3d_images)
    V, image = len(cams), f"{cams[0].width}x{cams[0].height}"
    times = {}
    for n in args.sizes:
        grid = cube(n)
        print(
            f"\n{n}^3, {V} views of {image} (cubic 2 m box; median of repeats after a warm-up; "
            f"peak traced memory of one run):"
        )
        res = {}
        for name, (label, fn) in ms.items():
            prev = times.get(name, {})
            if prev and n > max(prev) and n > 256:
                est = prev[max(prev)] * (n / max(prev)) ** 3
                if est > SKIP_ABOVE_S:
                    print(
                        f"  {label:38s} skipped: about {est:.0f} s a run ({prev[max(prev)]:.1f} s at "
                        f"{max(prev)}^3 x {(n / max(prev)) ** 3:.0f})"
                    )
                    continue
            try:
                t = measure(lambda: fn(grid), args.budget, args.max_repeats, args.slow)
            except Exception as e:  # a backend that cannot run here (e.g. an atlas beyond GL's limit)
                print(f"  {label:38s} failed: {e}")
                continue
            res[name] = t
            times.setdefault(name, {})[n] = t.median_s
        # The stage: the silhouettes' box, the carve on its tight grid (n along its longest side), hole filling.
        for name, backend in (("stage_octree", "octree"), ("stage_cpu", "cpu")):
            t = measure(
                lambda: hull.visual_hull(cams, masks, n, backend=backend), args.budget, args.max_repeats, args.slow
            )
            res[name] = t
            times.setdefault(name, {})[n] = t.median_s
        base = res["octree"].median_s
        labels = {
            **{k: v[0] for k, v in ms.items()},
            "stage_octree": "stage: box + octree + fill (tight grid)",
            "stage_cpu": "stage: box + sweep + fill",
        }
        for name, t in res.items():
            extra = f" ({t.note})" if t.note else f" ({t.repeats} runs)"
            mem = f"{t.peak_mib:7.1f} MiB" if np.isfinite(t.peak_mib) and name != "open3d_carve" else "  (not traced)"
            print(f"  {labels[name]:38s} {t.median_s * 1000:10.2f} ms {t.median_s / base:8.1f} x octree  {mem}{extra}")
            rows.append(
                {
                    "resolution": n,
                    "views": V,
                    "image": image,
                    "method": name,
                    "median_s": t.median_s,
                    "repeats": t.repeats,
                    "peak_traced_mib": t.peak_mib,
                    "ratio_to_octree": t.median_s / base,
                }
            )
        occ = res["octree"].result
        if "cpu_sweep" in res:
            sweep = res["cpu_sweep"].result
            print(
                f"  octree vs CPU sweep: {int((occ != sweep).sum())} of {occ.size} voxels differ "
                f"(agreement {float((occ == sweep).mean()):.7f}; exact half-pixel ties)"
            )
        if "conservative" in res:
            same = np.array_equal(res["octree_conservative"].result, res["conservative"].result)
            print(f"  octree footprint test identical to carve_conservative: {same}")
        if "numpy_projection" in res:
            print(
                f"  octree vs NumPy projection: agreement {float((occ == res['numpy_projection'].result).mean()):.7f}"
            )
        if n == 128 and "open3d_carve" in res:
            # In turns, here: measured after the larger sizes, the octree ran 3.3 ms in turns
            # against 2.8 ms alone in the same run (the cause was not found).
            o3d_s, oct_s, ratios = args.turns = interleaved_ratio(cams, masks, o3d_images)
            print(
                f"  Open3D and the octree in turns ({TURNS['rounds']} rounds of 1 Open3D run, "
                f"{TURNS['warm']} + {TURNS['batch']} octree runs): "
                f"Open3D {o3d_s * 1000:.1f} ms, octree {oct_s * 1000:.2f} ms, {o3d_s / oct_s:.0f} x "
                f"(per round {np.min(ratios):.0f} to {np.max(ratios):.0f} x)"
            )
            rows.append(
                {
                    "resolution": 128,
                    "views": V,
                    "image": image,
                    "method": "open3d_over_octree_in_turns",
                    "median_s": o3d_s,
                    "repeats": len(ratios),
                    "peak_traced_mib": float("nan"),
                    "ratio_to_octree": o3d_s / oct_s,
                }
            )
    return times


TURNS = {"rounds": 15, "warm": 5, "batch": 40}  # the in-turns measurement of the targets' ratio


def interleaved_ratio(
    cams,
    masks,
    o3d_images,
    n: int = 128,
    rounds: int = TURNS["rounds"],
    warm: int = TURNS["warm"],
    batch: int = TURNS["batch"],
):
    """Open3D's carve against the octree's, run in turns: one Open3D run, then ``warm`` untimed
    and ``batch`` timed octree runs, ``rounds`` times, so that both meet the same phases of a
    shared machine, which drift over seconds. (Right after Open3D's run the first few octree
    runs are up to 1.7 times slower here: caches and the core's state are Open3D's; that is the
    warm-up.) Returns the two medians and the per-round ratios."""
    grid = cube(n)
    o3d_t, oct_t, ratios = [], [], []
    for _ in range(rounds + 1):  # the first round is the warm-up of both
        t = time.perf_counter()
        open3d_carve(cams, grid, o3d_images)
        t_o3d = time.perf_counter() - t
        for _ in range(warm):
            hull.carve_octree(cams, masks, grid)
        ts = []
        for _ in range(batch):
            t = time.perf_counter()
            hull.carve_octree(cams, masks, grid)
            ts.append(time.perf_counter() - t)
        o3d_t.append(t_o3d)
        oct_t.append(ts)
        ratios.append(t_o3d / float(np.median(ts)))
    o3d_t, oct_t, ratios = o3d_t[1:], np.concatenate(oct_t[1:]), np.array(ratios[1:])
    return float(np.median(o3d_t)), float(np.median(oct_t)), ratios


def bench_series(args, key, settings, cams_masks, rows, path, peer=True):
    """Hull time against views or image size at the given resolutions (octree, sweep; Open3D at 128)."""
    out = {}
    print(f"\nhull against {key} (cubic 2 m box):")
    for setting, (cams, masks) in zip(settings, cams_masks):
        V, image = len(cams), f"{cams[0].width}x{cams[0].height}"
        import open3d as o3d

        o3d_images = [o3d.geometry.Image(np.ascontiguousarray(m.astype(np.float32))) for m in masks]
        ms = methods(cams, masks, o3d_images)
        for n in args.series_sizes:
            for name in ("octree", "cpu_sweep") + (("open3d_carve",) if peer and n <= 128 else ()):
                t = measure(
                    lambda: ms[name][1](cube(n)), args.budget, args.max_repeats, args.slow, memory=(name == "octree")
                )
                out.setdefault((name, n), {})[setting] = t.median_s
                mem = f", {t.peak_mib:.0f} MiB" if np.isfinite(t.peak_mib) else ""
                print(
                    f"  {V:2d} views {image:>9s} {n}^3 {name:14s} {t.median_s * 1000:9.2f} ms ({t.repeats} runs{mem})"
                )
                rows.append(
                    {
                        "resolution": n,
                        "views": V,
                        "image": image,
                        "method": name,
                        "median_s": t.median_s,
                        "repeats": t.repeats,
                        "peak_traced_mib": t.peak_mib,
                    }
                )
    write_csv(path, rows)
    return out


# ---------------------------------------------------------------- the later stages
def bench_stages(args, ds, cams, masks, rows):
    from avatar_steps import body, color, divide, mapping, reference, skeleton, slicing
    from avatar_steps.render import MeshRenderer

    image = f"{cams[0].width}x{cams[0].height}"
    h = hull.visual_hull(cams, masks, 128)

    def add(name, t, res=128, views=len(cams)):
        rows.append(
            {
                "resolution": res,
                "views": views,
                "image": image,
                "method": name,
                "median_s": t.median_s,
                "repeats": t.repeats,
                "peak_traced_mib": t.peak_mib,
            }
        )
        return t.median_s

    def pose():
        sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
        skeleton.fit_skeleton(h.occupancy, h.grid, sl)

    m = lambda fn, reps=args.stage_repeats: measure(fn, 1e9, reps, 1e9)  # noqa: E731  (a fixed number of runs)
    t_pose = add("slicing_and_skeleton", m(pose))
    t_slices = add(
        "slicing_and_tracking",
        m(lambda: slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)),
    )
    print(
        f"\npose stage at 128^3 (grid {h.grid.shape}, median of {args.stage_repeats}): slicing + tracking "
        f"{t_slices * 1000:.1f} ms, slicing + skeleton {t_pose * 1000:.1f} ms"
    )
    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    al = reference.align(reference.make_reference(), skeleton.fit_skeleton(h.occupancy, h.grid, sl).joints)
    renderer = MeshRenderer(al.vertices, al.faces, reference.PART_COLORS[al.parts], al.parts)
    k = iter(range(10**9))
    t_ref = add(
        "render_reference_view",
        m(lambda: renderer.render(cams[next(k) % len(cams)]), max(10, args.stage_repeats)),
        0,
        1,
    )
    print(
        f"aligned reference ({len(al.faces)} triangles), one {image} view (silhouette, parts, depth): "
        f"{t_ref * 1000:.1f} ms"
    )
    hv, hf = hull.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    ref_views = reference.render_views(al.vertices, al.faces, al.parts, cams)
    rigid = [body.PARTS.index(p) for p in body.RIGID_PARTS]
    t_div = add(
        "divide_parts",
        m(lambda: divide.subject_part_maps(cams, masks, hv, hf, divide.label_points(hv, al.vertices, al.parts))),
    )
    sub = divide.subject_part_maps(cams, masks, hv, hf, divide.label_points(hv, al.vertices, al.parts))

    def displace():
        return mapping.reshape_paper(
            al.vertices,
            al.faces,
            cams,
            [v.part for v in ref_views],
            [v.depth for v in ref_views],
            sub,
            len(body.PARTS),
            10,
            rigid,
            al.parts,
        )

    t_disp = add("displace", m(displace))
    print(
        f"geometry stage, {len(cams)} views: divide_parts {t_div * 1000:.1f} ms, displace (map, unproject, "
        f"merge) {t_disp * 1000:.1f} ms, together {(t_div + t_disp) * 1000:.1f} ms"
    )
    shape = displace().vertices
    t_refine = add(
        "refine_silhouettes",
        m(lambda: mapping.refine_silhouettes(shape, al.faces, cams, masks, 4, rigid_parts=rigid, parts=al.parts), 3),
    )
    t_col = add("color", m(lambda: color.vertex_colors(shape, al.faces, cams, ds.images, masks)))
    print(
        f"silhouette refinement (4 iterations, {len(cams)} views): {t_refine * 1000:.0f} ms; "
        f"colouring {len(cams)} views: {t_col * 1000:.1f} ms"
    )


# ---------------------------------------------------------------- output
def write_csv(path: Path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")


def plot(times, views_t, images_t, args, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    names = {
        "octree": "octree",
        "cpu_sweep": "CPU plane sweep",
        "gl_sweep": "moderngl sweep",
        "octree_conservative": "octree, footprint",
        "conservative": "footprint sweep",
        "numpy_projection": "NumPy projection",
        "open3d_carve": "Open3D carve",
        "stage_octree": "stage (box + octree + fill)",
        "stage_cpu": "stage (box + sweep + fill)",
    }
    colours = dict(zip(names, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.2))
    ax = axes[0]
    for name, by_n in times.items():
        ns = sorted(by_n)
        ts = [by_n[n] for n in ns]
        style = "-o" if name in ("octree", "cpu_sweep", "stage_octree") else "--."
        ax.loglog(
            ns,
            np.array(ts) * 1000,
            style,
            color=colours[name],
            label=f"{names[name]}: N^{exponent(ns, ts):.2f} ({ns[0]}..{ns[-1]})",
        )
    ax.set_xlabel("voxels along a side N (cubic 2 m box)")
    ax.set_title("hull against resolution, 8 views of 256x512")
    ax.set_xticks(args.sizes, [str(n) for n in args.sizes])
    ax.legend(fontsize=7.5)
    for ax, series, xlabel, title in (
        (axes[1], views_t, "views", "against views, 256x512"),
        (axes[2], images_t, "megapixels per image", "against image size, 8 views"),
    ):
        for (name, n), by_x in sorted(series.items(), key=lambda kv: (kv[0][1], kv[0][0])):
            xs = sorted(by_x)
            ts = [by_x[x] for x in xs]
            xv = np.array(xs, float) if xlabel == "views" else np.array(xs, float) / 1e6
            ax.loglog(
                xv,
                np.array(ts) * 1000,
                "-o" if n <= 128 else "--s",
                color=colours[name],
                label=f"{names[name]} {n}^3: x^{exponent(xv, ts):.2f}",
            )
        ax.set_xlabel(xlabel)
        ax.set_title(f"hull {title}")
        if xlabel == "views":
            ax.set_xticks(args.views, [str(v) for v in args.views])
        elif series:
            ticks = sorted({x / 1e6 for by_x in series.values() for x in by_x})
            ax.set_xticks(ticks, [f"{t:.2g}" for t in ticks])
        if series:
            ax.legend(fontsize=7.5)
    for ax in axes:
        ax.set_ylabel("time (ms)")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# ---------------------------------------------------------------- any dataset
def dataset_stages(root: Path, views, resolution: int, backend: str = "octree"):
    """Segmentation, calibration and the hull stage (box, carve, hole filling) of a dataset
    folder, as ``reconstruct`` runs them; (cameras, masks, timings s)."""
    from avatar_steps.dataset import Dataset, dataset_cameras, segment_params, segment_views, select_views, view_stubs
    from avatar_steps.pipeline import Options, carve

    ds = Dataset(root)
    t = time.perf_counter()
    masks = segment_views(ds, view_stubs(ds), segment_params(None), [])
    t_seg = time.perf_counter() - t
    t = time.perf_counter()
    cams, _ = dataset_cameras(ds, masks)
    t_cal = time.perf_counter() - t
    idx = select_views(len(cams), views)
    cams, masks = [cams[i] for i in idx], [masks[i] for i in idx]
    t = time.perf_counter()
    carve(cams, masks, Options(resolution=resolution, backend=backend))
    return cams, masks, {"segment": t_seg, "calibrate": t_cal, "visual_hull": time.perf_counter() - t}


def dataset_main(args) -> None:
    """``--dataset DIR``: cold (fresh processes: imports, segmentation, calibration, the hull
    stage) and warm (in this process) figures of the hull on a user's own dataset."""
    import json
    import subprocess
    import sys

    root, views, n = Path(args.dataset), (args.views or [None])[0], args.resolution
    if args.once:
        t = time.perf_counter()
        _, _, timings = dataset_stages(root, views, n)
        print(json.dumps({**timings, "in_process_s": time.perf_counter() - t}))
        return
    cmd = [sys.executable, __file__, "--dataset", str(root), "--resolution", str(n), "--once"]
    cmd += ["--views", str(views)] if views else []
    colds = []
    for _ in range(args.cold_runs):
        t = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        colds.append(time.perf_counter() - t)
        if p.returncode:
            raise SystemExit(p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"status {p.returncode}")
        last = json.loads(p.stdout.strip().splitlines()[-1])
    cams, masks, _ = dataset_stages(root, views, n)
    from avatar_steps.pipeline import Options, carve

    print(
        f"machine: {cpu_model()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; {root.name}, "
        f"{len(cams)} views of {cams[0].width}x{cams[0].height}, {n}^3"
    )
    print(
        f"cold: a fresh process (imports, segmentation, calibration, the hull stage) {np.median(colds):.2f} s "
        f"(median of {len(colds)}: {', '.join(f'{c:.2f}' for c in colds)}); in the last one: "
        + ", ".join(f"{k} {v * 1000:.1f} ms" for k, v in last.items())
    )
    rows = []
    for backend in ("octree", "cpu"):
        tm = measure(lambda b=backend: carve(cams, masks, Options(resolution=n, backend=b)), args.budget, 201, 3.0)
        print(f"warm: the hull stage, {backend:6s} {tm.median_s * 1000:8.2f} ms (median of {tm.repeats})")
        rows.append({"dataset": root.name, "what": f"visual_hull_{backend}", "median_s": tm.median_s})
    tm = measure(lambda: dataset_stages(root, views, n), args.budget, 21, 3.0, memory=False)
    print(f"warm: segmentation, calibration and hull {tm.median_s * 1000:8.1f} ms (median of {tm.repeats})")
    rows += [
        {"dataset": root.name, "what": "stages_warm", "median_s": tm.median_s},
        {"dataset": root.name, "what": "cold_process", "median_s": float(np.median(colds))},
    ]
    write_csv(Path(args.out) / "hull_dataset.csv", rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", help="time the hull on this dataset folder instead (cold and warm figures)")
    ap.add_argument("--resolution", type=int, default=128, help="with --dataset: voxels along the box's longest side")
    ap.add_argument("--cold-runs", type=int, default=3, help="with --dataset: fresh processes timed")
    ap.add_argument("--once", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 256, 512])
    ap.add_argument("--views", type=int, nargs="+", default=None, help="view counts (default 4 8 16; --dataset: K)")
    ap.add_argument("--images", nargs="+", default=["256x512", "512x1024", "1024x2048"])
    ap.add_argument("--series-sizes", type=int, nargs="+", default=[128, 512])
    ap.add_argument("--budget", type=float, default=1.0, help="seconds of timed runs per figure (5..max repeats)")
    ap.add_argument(
        "--max-repeats",
        type=int,
        default=201,
        help="at most this many timed runs (at least 5): the fast methods' medians steady on a shared machine",
    )
    ap.add_argument("--slow", type=float, default=3.0, help="a warm-up longer than this is the only run")
    ap.add_argument("--stage-repeats", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="64 and 128 only, few repeats, no series, no stages")
    ap.add_argument("--out", default=str(OUT))
    args = ap.parse_args()
    if args.dataset:
        return dataset_main(args)
    args.views = args.views or [4, 8, 16]
    args.turns = None
    if args.quick:
        args.sizes, args.budget, args.max_repeats = [64, 128], 0.2, 5
    out = Path(args.out)

    import open3d as o3d

    t0 = time.perf_counter()
    ds, cams, masks = render()
    o3d_images = [o3d.geometry.Image(np.ascontiguousarray(m.astype(np.float32))) for m in masks]
    print(
        f"machine: {cpu_model()}, {os.cpu_count()} cores; numpy {np.__version__}, open3d {o3d.__version__}; "
        f"wolf, {len(cams)} views of {cams[0].width}x{cams[0].height}"
    )
    rows = []
    times = bench_resolution(args, cams, masks, o3d_images, rows)
    write_csv(out / "hull.csv", rows)
    print("\ngrowth exponent in N (least-squares slope of log time against log N):")
    for name, by_n in times.items():
        ns = sorted(by_n)
        print(f"  {name:20s} {exponent(ns, [by_n[n] for n in ns]):5.2f}  over {ns[0]}..{ns[-1]}")
    if "octree" in times and 128 in times["octree"]:
        o, t = times["octree"], times
        line = f"\ntargets: octree at 128^3 {o[128] * 1000:.2f} ms (under 5 ms)"
        if args.turns is not None:
            o3d_s, oct_s, ratios = args.turns
            line += (
                f", {o3d_s / oct_s:.0f} x faster than Open3D in turns ({t['open3d_carve'][128] / o[128]:.0f} x "
                f"from the medians above; at least 150 x)"
            )
        if 512 in o:
            line += f"; 512^3 {o[512] * 1000:.1f} ms (under 150 ms)"
        ns = sorted(o)
        line += f"; exponent {exponent(ns, [o[n] for n in ns]):.2f} (below 2.3)"
        print(line)
    views_t, images_t = {}, {}
    if not args.quick:
        sets = [(cams, masks) if v == len(cams) else render(views=v)[1:] for v in args.views]
        views_t = bench_series(args, "views", args.views, sets, [], out / "hull_views.csv")
        sizes = [tuple(int(x) for x in s.split("x")) for s in args.images]
        sets = [(cams, masks) if (w, h) == (cams[0].width, cams[0].height) else render(8, w, h)[1:] for w, h in sizes]
        images_t = bench_series(
            args, "image size", [w * h for w, h in sizes], sets, [], out / "hull_images.csv", peer=False
        )
        for title, series in (("views", views_t), ("image pixels", images_t)):
            print(f"growth exponent in {title}:")
            for (name, n), by_x in sorted(series.items()):
                xs = sorted(by_x)
                print(f"  {name:14s} {n}^3  {exponent(xs, [by_x[x] for x in xs]):5.2f}")
    plot(times, views_t, images_t, args, out / "hull_scaling.png")
    if not args.quick:
        stage_rows = []
        bench_stages(args, ds, cams, masks, stage_rows)
        write_csv(out / "stages.csv", stage_rows)
    print(f"\nbench_hull: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()

"""Benchmark: the CPU plane-sweep hull against its peers, and the pose stage, in one run.

8 views of 256x512 (the wolf spec), a cubic 2 m box at 64^3, 128^3 and 256^3
voxels (the same grid for every method). Prints the median of repeated runs
after a warm-up, and the ratios to the CPU sweep; writes benchmarks/out/hull.csv.

    .venv/bin/python benchmarks/bench_hull.py [--sizes 64 128 256] [--repeats 7]
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import time
from pathlib import Path

import numpy as np
import yaml

from avatar_steps import hull, synthetic
from avatar_steps.silhouette import segment

HERE = Path(__file__).resolve().parent


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def numpy_projection(cams, masks, grid: hull.Grid, chunk: int = 1 << 21) -> np.ndarray:
    """Peer: project every voxel centre into every view (nearest pixel), plain NumPy."""
    xs, ys, zs = (grid.centers(a) for a in range(3))
    n = np.prod(grid.shape)
    out = np.empty(n, bool)
    ii = np.arange(n)
    for s in range(0, n, chunk):
        idx = ii[s:s + chunk]
        i, r = np.divmod(idx, grid.shape[1] * grid.shape[2])
        j, k = np.divmod(r, grid.shape[2])
        X = np.stack([xs[i], ys[j], zs[k]], axis=1)
        inside = np.ones(len(idx), bool)
        for c, m in zip(cams, masks):
            uv, _ = c.project(X)
            p = np.floor(uv + 0.5).astype(np.int64)
            ok = (p[:, 0] >= 0) & (p[:, 1] >= 0) & (p[:, 0] < c.width) & (p[:, 1] < c.height)
            hit = np.zeros(len(idx), bool)
            hit[ok] = m[p[ok, 1], p[ok, 0]]
            inside &= hit
        out[s:s + chunk] = inside
    return out.reshape(grid.shape)


def open3d_carve(cams, masks, grid: hull.Grid, images):
    """Peer: Open3D's VoxelGrid.carve_silhouette over a dense grid (grid creation excluded)."""
    import open3d as o3d

    size = grid.voxel_size * np.array(grid.shape)
    vg = o3d.geometry.VoxelGrid.create_dense(grid.origin, np.zeros(3), grid.voxel_size, *size)
    for c, img in zip(cams, images):
        params = o3d.camera.PinholeCameraParameters()
        params.intrinsic = o3d.camera.PinholeCameraIntrinsic(c.width, c.height, c.K[0, 0], c.K[1, 1], c.K[0, 2], c.K[1, 2])
        params.extrinsic = c.gl_view()
        vg.carve_silhouette(img, params, keep_voxels_outside_image=False)
    return vg


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 256])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default=str(HERE / "out" / "hull.csv"))
    args = ap.parse_args()

    import open3d as o3d

    spec = synthetic.parse_spec(yaml.safe_load((HERE.parent / "datasets_synthetic" / "wolf.yaml").read_text()), "wolf.yaml")
    ds = synthetic.render_spec(spec)
    cams = ds.cameras
    masks = [segment(i, b) for i, b in zip(ds.images, ds.backgrounds)]
    o3d_images = [o3d.geometry.Image(np.ascontiguousarray(m.astype(np.float32))) for m in masks]

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"{len(cams)} views of {cams[0].width}x{cams[0].height}; cubic 2 m box")
    rows = []
    for n in args.sizes:
        grid = hull.Grid(np.array([-1.0, -0.1, -1.0]), 2.0 / n, (n, n, n))
        reps = args.repeats if n <= 128 else max(3, args.repeats // 3)
        peer_reps = max(3, reps // 2) if n <= 128 else 3
        t = {
            "cpu_sweep": median_time(lambda: hull.carve_cpu(cams, masks, grid), reps),
            "cpu_sweep_stage": median_time(lambda: hull.visual_hull(cams, masks, n), reps),
            "gl_sweep": median_time(lambda: hull.carve_gl(cams, masks, grid), reps),
            "conservative": median_time(lambda: hull.carve_conservative(cams, masks, grid), peer_reps),
            "numpy_projection": median_time(lambda: numpy_projection(cams, masks, grid), peer_reps),
            "open3d_carve": median_time(lambda: open3d_carve(cams, masks, grid, o3d_images), peer_reps),
        }
        a = hull.carve_cpu(cams, masks, grid) >= len(cams)
        agree = float((a == numpy_projection(cams, masks, grid)).mean())
        base = t["cpu_sweep"]
        print(f"\n{n}^3 (median of {reps}; peers {peer_reps}); CPU sweep agrees with NumPy on {agree:.5f} of voxels")
        for k, v in t.items():
            print(f"  {k:18s} {v * 1000:10.1f} ms   {v / base:8.1f} x cpu_sweep")
            rows.append({"resolution": n, "method": k, "median_s": v, "ratio_to_cpu_sweep": v / base,
                         "views": len(cams), "image": f"{cams[0].width}x{cams[0].height}"})
    # The pose stage on the stage's own grid (128 voxels along the silhouettes' box).
    from avatar_steps import skeleton, slicing

    h = hull.visual_hull(cams, masks, 128)

    def pose():
        sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
        skeleton.fit_skeleton(h.occupancy, h.grid, sl)

    t_pose = median_time(pose, args.repeats)
    t_slices = median_time(lambda: slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size),
                           args.repeats)
    print(f"\npose stage at 128^3 (grid {h.grid.shape}, median of {args.repeats}): slicing + tracking "
          f"{t_slices * 1000:.1f} ms, slicing + skeleton {t_pose * 1000:.1f} ms")
    rows.append({"resolution": 128, "method": "slicing_and_skeleton", "median_s": t_pose, "ratio_to_cpu_sweep": float("nan"),
                 "views": len(cams), "image": f"{cams[0].width}x{cams[0].height}"})
    # One view of the aligned reference (silhouette, part id, depth) with the CPU renderer.
    from avatar_steps import reference
    from avatar_steps.render import MeshRenderer

    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    al = reference.align(reference.make_reference(), skeleton.fit_skeleton(h.occupancy, h.grid, sl).joints)
    renderer = MeshRenderer(al.vertices, al.faces, reference.PART_COLORS[al.parts], al.parts)
    k = iter(range(10 ** 9))
    t_ref = median_time(lambda: renderer.render(cams[next(k) % len(cams)]), max(10, args.repeats))
    print(f"aligned reference ({len(al.faces)} triangles), one {cams[0].width}x{cams[0].height} view "
          f"(silhouette, parts, depth): {t_ref * 1000:.1f} ms")
    rows.append({"resolution": 0, "method": "render_reference_view", "median_s": t_ref, "ratio_to_cpu_sweep": float("nan"),
                 "views": 1, "image": f"{cams[0].width}x{cams[0].height}"})
    # The geometry stage (paper method), 8 views: divide the silhouettes, then map, unproject, merge.
    from avatar_steps import body, divide, mapping

    hv, hf = hull.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    ref_views = reference.render_views(al.vertices, al.faces, al.parts, cams)
    rigid = [body.PARTS.index(p) for p in body.RIGID_PARTS]
    t_div = median_time(lambda: divide.subject_part_maps(cams, masks, hv, hf, divide.label_points(hv, al.vertices, al.parts)),
                        args.repeats)
    sub = divide.subject_part_maps(cams, masks, hv, hf, divide.label_points(hv, al.vertices, al.parts))
    t_disp = median_time(lambda: mapping.reshape_paper(al.vertices, al.faces, cams, [v.part for v in ref_views],
                                                       [v.depth for v in ref_views], sub, len(body.PARTS), 10, rigid,
                                                       al.parts), args.repeats)
    print(f"geometry stage, {len(cams)} views: divide_parts {t_div * 1000:.1f} ms, displace (map, unproject, "
          f"merge) {t_disp * 1000:.1f} ms, together {(t_div + t_disp) * 1000:.1f} ms")
    for name, v in (("divide_parts", t_div), ("displace", t_disp)):
        rows.append({"resolution": 128, "method": name, "median_s": v, "ratio_to_cpu_sweep": float("nan"),
                     "views": len(cams), "image": f"{cams[0].width}x{cams[0].height}"})
    # Colouring the avatar from 8 views (depth tests, weights, bilinear samples, harmonic fill).
    from avatar_steps import color

    shape = mapping.reshape_paper(al.vertices, al.faces, cams, [v.part for v in ref_views], [v.depth for v in ref_views],
                                  sub, len(body.PARTS), 10, rigid, al.parts).vertices
    t_refine = median_time(lambda: mapping.refine_silhouettes(shape, al.faces, cams, masks, 4, rigid_parts=rigid,
                                                              parts=al.parts), 3)
    t_col = median_time(lambda: color.vertex_colors(shape, al.faces, cams, ds.images, masks), args.repeats)
    print(f"silhouette refinement (4 iterations, {len(cams)} views): {t_refine * 1000:.0f} ms; "
          f"colouring {len(cams)} views: {t_col * 1000:.1f} ms")
    for name, v in (("refine_silhouettes", t_refine), ("color", t_col)):
        rows.append({"resolution": 128, "method": name, "median_s": v, "ratio_to_cpu_sweep": float("nan"),
                     "views": len(cams), "image": f"{cams[0].width}x{cams[0].height}"})
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()

"""Commands of the pose (paper section 3.1): slices and moments, the skeleton, their figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from avatar_steps import figures, io, skeleton, slicing
from avatar_steps import runfolder as rf
from avatar_steps.errors import require
from avatar_steps.pipeline import pose_stage, skeleton_or_fail, slice_stage
from avatar_steps.steps import check_output, info


def cmd_slices(args) -> None:
    """slices.json of a run folder: every blob of every slice, tracks and discontinuities."""
    run = Path(args.run)
    occ, grid = rf.read_hull_grid(run)
    pose = slice_stage(occ, grid)
    sl = pose.slices
    data = slicing.slices_to_json(sl, pose.extra)
    data["phantom_parts_litres"] = pose.phantoms
    data["elapsed_s"] = pose.timings["slice_moments"]
    io.write_json(run / rf.SLICES, data)
    info(
        f"{len(sl)} blobs in {len(set(sl.index.tolist()))} Y slices, {int(sl.track.max()) + 1} tracks, "
        f"{sum(1 for e in sl.events if set(e) & {'split', 'merge', 'change'})} discontinuities"
    )


def cmd_skeleton(args) -> None:
    """skeleton.json of a run folder (HAnim joints, 18 limbs, body-part boundaries)."""
    run = Path(args.run)
    require((run / rf.SLICES).is_file(), run / rf.SLICES, "(file)", "slices.json from the slice_moments stage")
    occ, grid = rf.read_hull_grid(run)
    # The views, where the run has them, for the pose search (where the slices do not show the
    # limbs); a bare hull gets the geometric skeleton alone.
    cams = masks = None
    if (run / rf.CAMERAS).is_file() and (run / rf.MASKS).is_dir():
        cams = rf.read_cameras(run)
        masks = rf.read_masks(run, cams)
    # The tracked slices are recomputed from the hull (deterministic, ~40 ms at 128^3)
    # rather than parsed back from slices.json, which is the report of them.
    pose = pose_stage(occ, grid, cams, masks)
    sk = skeleton_or_fail(pose.skeleton, run / rf.HULL)
    data = skeleton.skeleton_to_json(sk)
    data["elapsed_s"] = pose.timings["fit_skeleton"] + pose.timings.get("pose_search", 0.0)
    io.write_json(run / rf.SKELETON, data)
    how = {"skeleton": "", "refined": " (refined by the body model)"}.get(sk.source)
    how = f" (the body model's pose search: {sk.search['winner']})" if how is None else how
    info(f"skeleton: {len(sk.joints)} joints, body {sk.height:.2f} m, facing {np.round(sk.forward, 2).tolist()}{how}")


def cmd_figures(args) -> None:
    """The pose figures of a run folder: figures/hull_centroids.png and figures/slice_ellipses.png."""
    run = Path(args.run)
    out = Path(args.out) if args.out else run / rf.FIGURES
    check_output(out)
    occ, grid = rf.read_hull_grid(run)
    sl = slicing.slice_volume(occ, grid)
    skel = io.read_json(run / rf.SKELETON) if (run / rf.SKELETON).is_file() else None
    big = sl.area >= max(4e-4, grid.voxel_size**2)
    name = args.title or run.name
    with io.atomic_path(out / "hull_centroids.png") as tmp:
        figures.hull_centroids(occ, grid, sl.centroid[big], skel, tmp, title=f"{name}: hull, centroids, skeleton")
    with io.atomic_path(out / "slice_ellipses.png") as tmp:
        figures.slice_ellipses(
            sl.centroid[big],
            sl.orientation[big],
            sl.alpha[big],
            sl.beta[big],
            tmp,
            title=f"{name}: slices and fitting ellipses",
        )
    info(f"figures in {out}")


def add_parser(sub) -> None:
    p = sub.add_parser("slices", help="slices.json: blobs, moments, tracks of the hull's slices")
    p.add_argument("run", help="a run folder with hull.npz")
    p.set_defaults(func=cmd_slices)

    p = sub.add_parser("skeleton", help="skeleton.json: the 18-limb HAnim skeleton fitted to the hull")
    p.add_argument(
        "run", help="a run folder with hull.npz and slices.json (and cameras.json, masks/ for the pose search)"
    )
    p.set_defaults(func=cmd_skeleton)

    p = sub.add_parser("figures", help="pose figures (the paper's figures 14 and 6) as PNG")
    p.add_argument("run")
    p.add_argument("--out", default=None, help="folder (default RUN/figures)")
    p.add_argument("--title", default=None)
    p.set_defaults(func=cmd_figures)

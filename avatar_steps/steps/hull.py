"""The visual hull command (paper section 2.2): the plane sweep over a segment folder."""

from __future__ import annotations

import time
from pathlib import Path

from avatar_steps import io, pieces
from avatar_steps import runfolder as rf
from avatar_steps.dataset import select_views
from avatar_steps.errors import require
from avatar_steps.pipeline import MIN_POSE_VIEWS, Options, carve
from avatar_steps.steps import check_output, info, options_from_args, setting


def cmd_hull(args) -> None:
    """Visual hull from a segment folder (masks/ + cameras.json): hull.npz, hull_mesh.ply."""
    opts = options_from_args(args)
    seg, out = Path(args.silhouettes), Path(args.out)
    check_output(out, [seg])
    cams_all = io.read_cameras(seg / rf.CAMERAS)
    idx = select_views(len(cams_all), args.views)
    cams = [cams_all[i] for i in idx]
    masks = rf.read_masks(seg, cams)
    for c, m in zip(cams, masks):
        require(bool(m.any()), rf.mask_path(seg, c.id), "silhouette", "a non-empty silhouette")
    prior = {}
    if (seg / rf.SEGMENT_INFO).is_file():
        prior = io.read_json(seg / rf.SEGMENT_INFO).get("timings_s", {})
    t = time.perf_counter()
    h, kept = pieces.one_body_views(carve, cams, masks, opts, MIN_POSE_VIEWS)
    elapsed = time.perf_counter() - t
    left_out = [c.id for i, c in enumerate(cams) if i not in kept]
    cams, masks = [cams[i] for i in kept], [masks[i] for i in kept]
    # The hull starts a run folder: no file of an earlier run's later stages stays beside it.
    gone = rf.clear_later_stages(out) if out.is_dir() else []
    rf.write_hull_outputs(
        out, cams, masks, h, {**prior, "visual_hull": elapsed}, opts.backend, opts.conservative, left_out=left_out
    )
    report_left_out(left_out)
    if gone:
        info(f"removed {len(gone)} files of an earlier run from {out}: {', '.join(gone)}")
    info(f"hull {h.grid.shape} from {len(cams)} views: {int(h.occupancy.sum())} voxels in {elapsed:.3f} s")


def report_left_out(ids) -> None:
    """The stderr line for views the hull left out (``pieces.one_body_views``), where there are any."""
    if ids:
        info(
            f"left out {', '.join(ids)}: with it the hull is several bodies side by side (its silhouette cuts the body)"
        )


def add_hull_args(p) -> None:
    """The hull's flags, shared by ``hull`` and ``reconstruct``."""
    d = Options()
    p.add_argument(
        "--resolution",
        type=setting("resolution"),
        default=d.resolution,
        help="voxels along the box's longest side (8..1024)",
    )
    p.add_argument("--views", type=setting("views"), default=d.views, help="use K views taken evenly (default: all)")
    p.add_argument(
        "--backend",
        choices=["octree", "cpu", "gl"],
        default=d.backend,
        help="hull carving: coarse-to-fine octree (default; the plane sweep's voxels), the paper's plane "
        "sweep on the CPU (OpenCV) or through moderngl",
    )
    p.add_argument(
        "--conservative", action="store_true", help="test whole voxel footprints (hull contains the subject)"
    )
    p.add_argument(
        "--margin",
        type=setting("margin"),
        default=d.margin,
        help="grow the silhouettes by N pixels before carving (for a rough calibration; 0..200)",
    )


def add_parser(sub) -> None:
    p = sub.add_parser("hull", help="visual hull by the plane sweep")
    p.add_argument("silhouettes", help="a segment folder: masks/ and cameras.json")
    p.add_argument("out", help="the run folder to write")
    add_hull_args(p)
    p.set_defaults(func=cmd_hull)

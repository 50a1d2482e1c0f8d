"""Commands of the reference body (paper section 3.2): align it, render it, its figure."""

from __future__ import annotations

import time
from pathlib import Path

from avatar_steps import figures, io, reference
from avatar_steps import runfolder as rf
from avatar_steps.dataset import Dataset
from avatar_steps.errors import require
from avatar_steps.pipeline import align_stage, aligned_info, check_reference
from avatar_steps.steps import check_output, info, parse_shape, setting

# The joints the alignment needs from skeleton.json.
ALIGN_JOINTS = ("HumanoidRoot", "l_hip", "r_hip", "vl1", "head_top", "l_ankle", "r_ankle")


def reference_args(args):
    """(shape, faces) of the reference from the command line, checked."""
    shape, faces = parse_shape(getattr(args, "shape", None)), getattr(args, "faces", None)
    check_reference(shape, faces)
    return shape, faces


def cmd_align(args) -> None:
    """aligned.ply (part label per vertex) and aligned.json (posed joints, transform) of a run folder."""
    run = Path(args.run)
    shape, faces = reference_args(args)
    skel = io.read_json(run / rf.SKELETON)
    require("joints" in skel, run / rf.SKELETON, "joints", "the joints of the fit_skeleton stage")
    missing = [j for j in ALIGN_JOINTS if j not in skel["joints"]]
    require(not missing, run / rf.SKELETON, f"joints.{missing[0] if missing else ''}", "present")
    t = time.perf_counter()
    ref, al = align_stage(skel["joints"], skel.get("height_m"), shape, faces)
    elapsed = time.perf_counter() - t
    rf.write_aligned(run, al, {**aligned_info(ref, al), "elapsed_s": elapsed})
    info(f"aligned reference: {len(al.faces)} faces, scale {al.scale:.3f}")


def cmd_render_reference(args) -> None:
    """reference/<id>.npz (mask, part, depth, face, vertex) and <id>_parts.png for every view of a run."""
    run = Path(args.run)
    out = Path(args.out) if args.out else run / rf.REFERENCE
    check_output(out)
    V, F, parts = rf.read_aligned(run)
    cams = rf.read_cameras(run)
    t = time.perf_counter()
    views = reference.render_views(V, F, parts, cams)
    elapsed = time.perf_counter() - t
    rf.write_reference_views(out, cams, views, elapsed)
    info(f"rendered the aligned reference in {len(cams)} views ({elapsed / len(cams) * 1000:.1f} ms a view)")


def cmd_reference_figure(args) -> None:
    """figures/subject_reference.png: subject and aligned reference side by side per view (figure 15)."""
    run = Path(args.run)
    out = Path(args.out) if args.out else run / rf.FIGURES / "subject_reference.png"
    check_output(out, [args.dataset], kind="file")
    ds = Dataset(args.dataset)
    cams = rf.read_cameras(run)
    subj = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    refs = [io.read_image(run / rf.REFERENCE / f"{c.id}_parts.png") for c in cams]
    with io.atomic_path(out) as tmp:
        figures.side_by_side(subj, refs, [c.id for c in cams], tmp, title=args.title or "subject and aligned reference")
    info(f"figure {out}")


def add_reference_args(p) -> None:
    p.add_argument("--shape", default=None, help="the reference's phenotype: six comma-separated values in 0..1")
    p.add_argument(
        "--faces", type=setting("faces"), default=None, help="decimate the reference to about this many triangles"
    )


def add_parser(sub) -> None:
    p = sub.add_parser("align", help="aligned.ply: the reference body posed and scaled to skeleton.json")
    p.add_argument("run")
    add_reference_args(p)
    p.set_defaults(func=cmd_align)

    p = sub.add_parser("render-reference", help="the aligned reference rendered from every camera of the run")
    p.add_argument("run")
    p.add_argument("--out", default=None)
    p.set_defaults(func=cmd_render_reference)

    p = sub.add_parser("reference-figure", help="subject and aligned reference side by side (figure 15)")
    p.add_argument("dataset")
    p.add_argument("run")
    p.add_argument("--out", default=None)
    p.add_argument("--title", default=None)
    p.set_defaults(func=cmd_reference_figure)

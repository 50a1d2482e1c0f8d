"""Commands of the avatar's shape (paper section 3.3, and the fit method): divide the
silhouettes into body parts, the paper's mapping, the body fit, and their figures."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from avatar_steps import divide, evaluate, figures, io
from avatar_steps import runfolder as rf
from avatar_steps.dataset import Dataset
from avatar_steps.errors import require
from avatar_steps.pipeline import DISPLACE_REFINE, Options, fit_stage, paper_stage, reference_of
from avatar_steps.render import MeshRenderer
from avatar_steps.steps import check_output, info, setting


def cmd_divide(args) -> None:
    """parts/<id>.png: each subject silhouette divided into the reference's body parts (0 = off, k + 1 = part k)."""
    run = Path(args.run)
    out = Path(args.out) if args.out else run / rf.PARTS
    check_output(out)
    cams = rf.read_cameras(run)
    masks = rf.read_masks(run, cams)
    V, F, parts = rf.read_aligned(run)
    hv, hf, _, _ = io.read_mesh(run / rf.HULL_MESH, field="hull mesh")
    t = time.perf_counter()
    maps = divide.subject_part_maps(cams, masks, hv, hf, divide.label_points(hv, V, parts))
    elapsed = time.perf_counter() - t
    rf.write_part_maps(out, cams, maps, elapsed)
    info(f"divided {len(cams)} silhouettes into body parts in {elapsed:.2f} s")


def cmd_displace(args) -> None:
    """avatar_paper.ply (the paper's mapping) and avatar_refined.ply (its outline snapped onto the
    silhouettes); avatar_paper.json names the one whose silhouettes match the masks better."""
    run = Path(args.run)
    cams = rf.read_cameras(run)
    masks = rf.read_masks(run, cams)
    V, F, parts = rf.read_aligned(run)
    ref_parts, ref_depths = rf.read_reference_views(run, cams)
    sub = rf.read_part_maps(run / rf.PARTS, cams)
    res = paper_stage(
        V,
        F,
        parts,
        cams,
        masks,
        ref_parts,
        ref_depths,
        sub,
        args.merge,
        args.smooth,
        args.refine,
        where=run / rf.ALIGNED,
    )
    attrs = {"part": parts.astype(np.int32), "views_seen": res.seen.astype(np.int32)}
    for name, X in res.candidates.items():
        rf.write_candidate(run, name, X, F, attrs)
    io.write_json(
        run / rf.PAPER_INFO,
        {
            "method": "paper",
            "merge": args.merge,
            "smooth": args.smooth,
            "refine": args.refine,
            "elapsed_s": res.timings["displace"],
            "refine_s": res.timings["refine"],
            "seen_share": float((res.seen > 0).mean()),
            "silhouette_iou_mean": res.scores,
            "avatar": res.best,
        },
    )
    info(
        f"avatar: {len(V)} vertices, {(res.seen > 0).mean():.1%} seen; silhouette IoU "
        + ", ".join(f"{k} {v:.3f}" for k, v in res.scores.items())
        + f"; the better: {res.best}"
    )


def cmd_fit(args) -> None:
    """avatar_fit.ply (the body model fitted to the silhouettes, then refined), fit.json, and
    avatar_shape.ply/.json: the avatar's shape by --method (fit, or the paper's better one)."""
    run = Path(args.run)
    start = rf.read_start(run)
    cams = rf.read_cameras(run)
    masks = rf.read_masks(run, cams)
    _, _, parts = rf.read_aligned(run)
    occ, origin, vs = io.read_hull(run / rf.HULL)
    ref = reference_of(start)
    t = time.perf_counter()
    res, V, F, times, iou = fit_stage(
        cams, masks, start, (occ.astype(bool), origin, vs), ref, args.iterations, args.freeform
    )
    elapsed = time.perf_counter() - t
    n = len(res.body_vertices)
    require(n == len(parts), run / rf.ALIGNED, "vertices", f"{n} vertices, as the fitted body")
    rf.write_fit(
        run,
        res,
        V,
        F,
        parts,
        {
            "silhouette_iou_mean": iou,
            "iterations": args.iterations,
            "freeform": args.freeform,
            "timings_s": times,
            "elapsed_s": elapsed,
        },
    )
    if args.method == "fit":
        source, joints = rf.AVATAR_FIT, res.joints
    else:
        paper = io.read_json(run / rf.PAPER_INFO)
        source, joints = rf.CANDIDATE.format(paper.get("avatar", "paper")), start["joints"]
    SV, SF, SC, sattrs = io.read_mesh(run / source, field="avatar")
    io.write_ply(run / rf.AVATAR_SHAPE, SV, SF, colors=SC, vertex_attributes=sattrs)
    io.write_json(run / rf.SHAPE_INFO, {"method": args.method, "source": source, "joints": joints})
    info(
        f"fit: {res.evaluations} evaluations, rms {res.rms_px:.2f} px, silhouette IoU {iou:.3f}, phenotype "
        + ", ".join(f"{x:.2f}" for x in res.shape)
        + f" in {elapsed:.2f} s; avatar_shape.ply = {source}"
    )


def cmd_avatar_figures(args) -> None:
    """figures/parts_pair.png (figure 10), figures/avatar.png (figure 16), figures/error_map.png."""
    run = Path(args.run)
    out = Path(args.out) if args.out else run / rf.FIGURES
    check_output(out, [args.dataset])
    ds = Dataset(args.dataset)
    cams = rf.read_cameras(run)
    name = args.title or run.name
    sub = rf.read_part_maps(run / rf.PARTS, cams)
    ref_parts, _ = rf.read_reference_views(run, cams)
    with io.atomic_path(out / "parts_pair.png") as tmp:
        figures.side_by_side(
            [rf.part_colors(m) for m in sub],
            [rf.part_colors(m) for m in ref_parts],
            [c.id for c in cams],
            tmp,
            title=f"{name}: subject (top) and reference (bottom) divided into body parts",
        )
    V, F, _, _ = io.read_mesh(run / rf.AVATAR, field="avatar")
    r = MeshRenderer(V, F, np.full((len(V), 3), 0.8))
    shaded = [r.render(c).rgb for c in cams]
    subj = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    masks = rf.read_masks(run, cams)
    with io.atomic_path(out / "input_views.png") as tmp:
        figures.side_by_side(
            subj,
            [np.where(m[..., None], im, 255).astype(np.uint8) for im, m in zip(subj, masks)],
            [c.id for c in cams],
            tmp,
            title=f"{name}: the input views and their segmented silhouettes",
            rows=("input", "segmented"),
        )
    with io.atomic_path(out / "avatar.png") as tmp:
        figures.side_by_side(
            subj,
            shaded,
            [c.id for c in cams],
            tmp,
            title=f"{name}: subject and reconstructed avatar",
            rows=("subject", "avatar"),
        )
    gt = ds.root / "gt" / "mesh.ply"
    if gt.is_file():
        gv, gf, _, _ = io.read_mesh(gt)
        d = evaluate.distance_to(None, None, V, scene=evaluate.truth_scene(gv, gf))
        with io.atomic_path(out / "error_map.png") as tmp:
            figures.error_map(V, F, d, cams, tmp, title=f"{name}: avatar, distance to the truth")
    info(f"figures in {out}")


def add_paper_args(p, refine: int) -> None:
    """The paper's mapping's flags, shared by ``displace`` and ``reconstruct``."""
    d = Options()
    p.add_argument(
        "--merge",
        choices=["mean", "lsq"],
        default=d.merge,
        help="merge of the views: the paper's mean, or least squares on the planes normal to the sight",
    )
    p.add_argument(
        "--refine",
        type=setting("refine"),
        default=refine,
        help="iterations snapping the outline onto the silhouettes after the mapping (0: none)",
    )
    p.add_argument(
        "--smooth",
        type=setting("smooth"),
        default=d.smooth,
        help="Laplacian smoothing steps of the merged displacement, hands and feet moved as a whole "
        "(0: the paper's plain mean, every vertex on its own)",
    )


def add_fit_args(p) -> None:
    """The fit method's flags, shared by ``fit`` and ``reconstruct``."""
    d = Options()
    p.add_argument(
        "--method",
        choices=["fit", "paper"],
        default=d.method,
        help="the avatar's shape: the body model fitted to the silhouettes (default; the lower surface "
        "error on every synthetic set) or the paper's mapping (the better of paper and refined)",
    )
    p.add_argument(
        "--iterations",
        type=setting("iterations"),
        default=d.iterations,
        help="Levenberg-Marquardt iterations of the fit",
    )
    p.add_argument(
        "--freeform",
        type=setting("freeform"),
        default=d.freeform,
        help="iterations of the free-form refinement (Laplacian-regularised, inside the hull; 0: none)",
    )


def add_parser(sub) -> None:
    p = sub.add_parser("divide", help="the subject's silhouettes divided into body parts (parts/<id>.png)")
    p.add_argument("run")
    p.add_argument("--out", default=None)
    p.set_defaults(func=cmd_divide)

    p = sub.add_parser("displace", help="the avatar: the reference reshaped by the 2D body-part mapping")
    p.add_argument("run")
    add_paper_args(p, DISPLACE_REFINE)
    p.set_defaults(func=cmd_displace)

    p = sub.add_parser("fit", help="the avatar by the fit method: the body model fitted to the silhouettes")
    p.add_argument("run")
    add_fit_args(p)
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("avatar-figures", help="figures 10 and 16 and the error map of a run")
    p.add_argument("dataset")
    p.add_argument("run")
    p.add_argument("--out", default=None)
    p.add_argument("--title", default=None)
    p.set_defaults(func=cmd_avatar_figures)

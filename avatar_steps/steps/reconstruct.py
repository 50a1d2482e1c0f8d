"""The whole pipeline in one process (:func:`avatar_steps.pipeline.run_pipeline`), written as
one run folder with the same files as the workflow's stages."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from avatar_steps import __version__, export, io, plausibility, skeleton, slicing, texture
from avatar_steps import runfolder as rf
from avatar_steps.dataset import Dataset, check_ground_truth
from avatar_steps.errors import InputError
from avatar_steps.pipeline import Options, run_pipeline, skeleton_or_fail
from avatar_steps.skirt import layer_parts
from avatar_steps.steps import THRESHOLD, check_output, info, options_from_args
from avatar_steps.steps.color import TEXTURE_SIZE
from avatar_steps.steps.evaluate import avatar_metrics, hull_metrics, hull_surface_metrics, pose_metrics, summary
from avatar_steps.steps.hull import add_hull_args, report_left_out
from avatar_steps.steps.reference import add_reference_args
from avatar_steps.steps.reshape import add_fit_args, add_paper_args


def write_reconstruction(out: Path, rec, options: Options) -> None:
    """The run folder of an in-process run: the files the workflow's stages write."""
    timings = rec.timings
    rf.write_hull_outputs(
        out,
        rec.cameras,
        rec.masks,
        rec.hull,
        timings,
        options.backend,
        options.conservative,
        rec.hull_mesh,
        rec.left_out,
    )
    io.write_json(
        out / rf.SLICES,
        {**slicing.slices_to_json(rec.pose.slices, rec.pose.extra), "elapsed_s": timings["slice_moments"]},
    )
    sk = skeleton_or_fail(rec.skeleton, out / rf.HULL)
    io.write_json(out / rf.SKELETON, {**skeleton.skeleton_to_json(sk), "elapsed_s": timings["fit_skeleton"]})
    if rec.aligned is None:
        return
    al = rec.aligned
    attrs = {"part": al.parts.astype(np.int32)}
    rf.write_aligned(out, al, rec.aligned_info)
    F = rec.faces
    if rec.paper is not None:
        for name, X in rec.paper.candidates.items():
            rf.write_candidate(out, name, X, al.faces, attrs)
    if rec.fit is not None:
        rf.write_fit(out, rec.fit, rec.fit_vertices, F, al.parts, {"timings_s": {"fit_body": timings["fit_body"]}})
    attrs = {"part": layer_parts(al.parts, rec.vertices).astype(np.int32)}
    io.write_ply(out / rf.AVATAR, rec.vertices, F, colors=rec.colors, vertex_attributes=attrs)
    io.write_json(out / rf.SHAPE_INFO, {"method": options.method, "joints": rec.joints})
    if rec.glb.texture is not None:
        rf.write_texture(out, rec.glb.atlas, rec.glb.texture)
        export.write_obj(out / rf.OBJ, rec.vertices, F, rec.glb.atlas, rf.TEXTURE)
    export.write_glb(out / rf.GLB, rec.glb)


def dataset_inputs(ds: Dataset) -> dict:
    """sha256 of every file of the dataset folder a reconstruction reads, by its path there:
    dataset.yaml, cameras.json, each view's image and its given mask or background plate, and
    the ground truth its metrics read."""
    paths = [ds.meta_path] + [ds.root / n for n in ("cameras.json",) if (ds.root / n).is_file()]
    for v in ds.view_ids:
        paths += [ds.image_path(v), ds.mask_path(v) or ds.background_path(v)]
    paths += [p for p in (ds.root / "gt" / n for n in ("mesh.ply", "body.ply", "joints.json")) if p.is_file()]
    return {p.relative_to(ds.root).as_posix(): rf.sha256(p) for p in paths if p is not None}


def cmd_reconstruct(args) -> None:
    """The whole pipeline in one process: masks, hull, slices, skeleton, aligned reference, the
    avatar (paper's mapping or fit), its colour and glTF, and metrics, into OUT (docs/conventions.md).

    OUT is written whole or not at all: into a temporary sibling, run.json last, then put in the
    place of an earlier OUT (``runfolder.staged_run``), under a lock against a second process."""
    opts = options_from_args(args)
    out = Path(args.out)
    check_output(out, [args.dataset], sibling=True, replaces=rf.RUN_MARKERS)
    ds = Dataset(args.dataset)
    check_ground_truth(ds)  # before the work: its metrics read gt/ last
    with rf.run_lock(out):
        rec = run_pipeline(ds, opts, avatar=not args.no_avatar)
        if isinstance(rec.skeleton, Exception):
            sk = rec.skeleton
            raise InputError(
                f"(visual hull at {opts.resolution}^3)",
                f"skeleton.{sk.part}",
                f"{sk.expected}; nothing written (the hull and slices commands write what was found)",
            )
        warnings = plausibility_warnings(rec, opts, strict=args.strict)
        inputs = dataset_inputs(ds)
        with rf.staged_run(out) as tmp:
            metrics = write_run(tmp, ds, rec, opts, warnings, args.texture_size)
            rf.write_run_info(
                tmp,
                {
                    "command": "reconstruct",
                    "version": __version__,
                    "dataset": str(ds.root),
                    "options": {
                        **dataclasses.asdict(opts),
                        "avatar": not args.no_avatar,
                        "texture_size": args.texture_size,
                    },
                    "inputs": inputs,
                },
            )
    report_left_out(rec.left_out)
    info(f"{ds.name}: {len(rec.cameras)} views, {opts.resolution}^3 -> {out}; " + summary(metrics))


def plausibility_warnings(rec, opts: Options, strict: bool = False) -> list:
    """The input check's predictions of a failure on these views and the views where the avatar
    disagrees with the silhouettes (``avatar_steps.plausibility``), each on one stderr line;
    with ``strict``, the first that predicts a failure refuses the run."""
    warnings = plausibility.check_warnings(rec.cameras, rec.masks, opts.margin)
    if rec.vertices is not None:
        warnings += plausibility.avatar_warnings(rec.vertices, rec.faces, rec.cameras, rec.masks)
    bad = [w for w in warnings if w["severity"] == "unusable"]
    if strict and bad:
        w = bad[0]
        raise InputError(
            f"(view {w['view']})" if w["view"] else "(views)",
            f"plausibility.{w['code']}",
            f"{w['message']}; nothing written (--strict)",
        )
    for w in warnings:
        info(f"warning: {w['severity']}: {w['code']}" + (f" [{w['view']}]" if w["view"] else "") + f": {w['message']}")
    return warnings


def write_run(
    out: Path, ds: Dataset, rec, opts: Options, warnings=(), texture_size: int = texture.DEFAULT_SIZE
) -> dict:
    """The run's files and its metrics.json (measured on the files written) into ``out``."""
    timings = rec.timings
    if rec.glb is not None and texture_size:  # the texture from the input views, read again
        images = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in rec.cameras]
        F = rec.faces
        rec.glb.atlas, baked, timings["texture_atlas"], timings["texture_bake"] = texture.texture_avatar(
            rec.vertices, F, rec.cameras, images, rec.masks, rec.colors, texture_size
        )
        rec.glb.texture = baked.texture
    t = time.perf_counter()
    write_reconstruction(out, rec, opts)
    timings["write"] = time.perf_counter() - t
    t = time.perf_counter()
    h = rec.hull
    metrics = hull_metrics(ds, h.occupancy, h.grid.origin, h.grid.voxel_size)
    metrics.update(hull_surface_metrics(out, ds))
    metrics.update(pose_metrics(ds, skeleton.skeleton_to_json(rec.skeleton)))
    if rec.aligned is not None:
        metrics.update(avatar_metrics(out, ds))
    timings["evaluate"] = time.perf_counter() - t
    metrics.update(
        {
            "timings_s": timings,
            "views": len(rec.cameras) + len(rec.left_out),
            "resolution": opts.resolution,
            "method": opts.method,
            **({"views_left_out": rec.left_out} if rec.left_out else {}),
        }
    )
    metrics["warnings"] = list(warnings)
    io.write_json(out / rf.METRICS, metrics)
    return metrics


def add_parser(sub) -> None:
    p = sub.add_parser("reconstruct", help="the whole pipeline in one process")
    p.add_argument("dataset")
    p.add_argument("out")
    add_hull_args(p)
    p.add_argument("--threshold", type=THRESHOLD, default=None, help="colour difference threshold (Lab units)")
    add_fit_args(p)
    add_paper_args(p, Options().refine)
    add_reference_args(p)
    p.add_argument("--no-avatar", action="store_true", help="stop after the skeleton (hull, slices, skeleton, metrics)")
    p.add_argument(
        "--texture-size",
        type=TEXTURE_SIZE,
        default=texture.DEFAULT_SIZE,
        help=f"texels a side of the baked texture (0: none; default {texture.DEFAULT_SIZE})",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="refuse the run (exit 2, nothing written) when the input check predicts a failure on these views or "
        "the avatar disagrees with a silhouette; otherwise these are warnings (stderr, metrics.json)",
    )
    p.set_defaults(func=cmd_reconstruct)

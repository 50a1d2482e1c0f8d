"""Command line: ``python -m avatar_steps SUBCOMMAND``; one subcommand per stage.

Every subcommand reads and validates all of its input before it writes
anything, writes each output atomically, and reports bad input as one line on
stderr (file, field, expectation) with exit status 2.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avatar_steps import io
from avatar_steps.errors import InputError, require

MAX_RESOLUTION = 1024


# ---------------------------------------------------------------- stage runners
def cmd_render(args) -> None:
    """Render a synthetic dataset from its spec."""
    from avatar_steps import synthetic

    spec_path = Path(args.spec)
    data = io.read_yaml(spec_path)
    if "population" in data:
        require(args.member is not None, spec_path, "population", "a --member K to render (a population spec)")
        data = synthetic.population_member(data, args.member, spec_path)
    spec = synthetic.parse_spec(data, spec_path, heldout=args.heldout)
    t = time.perf_counter()
    ds = synthetic.render_spec(spec, progress=True)
    synthetic.write_dataset(ds, spec, Path(args.out), spec_path)
    _info(f"rendered {len(ds.cameras)} views of {spec.name} into {args.out} in {time.perf_counter() - t:.2f} s")


def load_views(dataset: io.Dataset, views: int | None):
    """The dataset's cameras (given, or roughly calibrated from its turntable block), ``views``
    of them taken evenly."""
    cams, _ = dataset_cameras(dataset)
    idx = io.select_views(len(cams), views)
    return [cams[i] for i in idx]


def view_sizes(dataset: io.Dataset):
    """(id, width, height) of every view: from cameras.json, else the turntable block or the image."""
    if (dataset.root / "cameras.json").is_file():
        return [(c.id, c.width, c.height) for c in dataset.cameras()]
    tt = dataset.meta.get("turntable")
    require(tt is not None, dataset.root / "cameras.json", "(file)",
            "cameras.json, or a turntable block in dataset.yaml (CONVENTIONS.md)")
    require(len(tt["angles_deg"]) == len(dataset.view_ids), dataset.meta_path, "turntable.angles_deg",
            f"one angle per view ({len(dataset.view_ids)} views, {len(tt['angles_deg'])} angles)")
    if "image_size" in tt:
        w, h = tt["image_size"]
    else:
        img = io.read_image(dataset.image_path(dataset.view_ids[0]), field="image")
        h, w = img.shape[:2]
    return [(v, int(w), int(h)) for v in dataset.view_ids]


def dataset_cameras(dataset: io.Dataset, masks=None):
    """(cameras, calibration info): cameras.json when the set has it, else the rough turntable
    calibration (which measures the subject in ``masks`` when no focal length is given)."""
    if (dataset.root / "cameras.json").is_file():
        return dataset.cameras(), {"source": "cameras.json"}
    from avatar_steps import calibrate

    sizes = view_sizes(dataset)
    if masks is None:
        from types import SimpleNamespace

        stub = [SimpleNamespace(id=v, width=w, height=h) for v, w, h in sizes]
        masks = segment_views(dataset, stub, _segment_params(None))
    _, w, h = sizes[0]
    try:
        cams, info = calibrate.rough_cameras(dataset.meta["turntable"], [v for v, _, _ in sizes], masks, w, h)
    except ValueError as e:
        raise InputError(dataset.meta_path, "turntable", str(e)) from None
    return cams, {"source": "turntable", **info}


def segment_views(dataset: io.Dataset, cams, params, images: list | None = None):
    """Silhouettes of the given views: the given masks when present, else background subtraction.

    ``images``: a list that receives each view's decoded image (so it is decoded once). Views
    are decoded and segmented on a few threads (OpenCV's decoding and most of the NumPy work
    release the GIL); errors are raised for the first bad view, as in order."""
    import os
    from concurrent.futures import ThreadPoolExecutor

    from avatar_steps import silhouette

    def one(c):
        size = (c.width, c.height)
        mp = dataset.mask_path(c.id)
        img = io.read_image(dataset.image_path(c.id), size, field="image") if images is not None or mp is None else None
        if mp is not None:
            m = io.read_mask(mp, size, field="mask")
            src = mp
        else:
            bp = dataset.background_path(c.id)
            require(bp is not None, dataset.root / "backgrounds" / f"{c.id}.png", "background",
                    f"a background plate for view '{c.id}' (or a given mask in masks/)")
            plate = io.read_image(bp, size, field="background")
            m = silhouette.segment(img, plate, params)
            src = dataset.image_path(c.id)
        require(bool(m.any()), src, "silhouette",
                "a subject in view (the silhouette is empty: check the plate or the segment threshold)")
        return img, m

    try:
        workers = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        workers = os.cpu_count() or 1
    workers = max(1, min(4, workers, len(cams)))
    if workers == 1:
        done = [one(c) for c in cams]
    else:
        with ThreadPoolExecutor(workers) as pool:
            done = list(pool.map(one, cams))
    if images is not None:
        images.extend(img for img, _ in done)
    return [m for _, m in done]


def _segment_params(args):
    from avatar_steps.silhouette import SegmentParams

    p = SegmentParams()
    if args is None:
        return p
    if getattr(args, "threshold", None) is not None:
        p = SegmentParams(threshold=args.threshold, lightness_weight=p.lightness_weight)
    return p


def cmd_segment(args) -> None:
    """Silhouettes of every view of a dataset: OUT/masks/<id>.png and OUT/segment.json."""
    from types import SimpleNamespace

    ds = io.Dataset(args.dataset)
    t = time.perf_counter()
    views = [SimpleNamespace(id=v, width=w, height=h) for v, w, h in view_sizes(ds)]
    masks = segment_views(ds, views, _segment_params(args))
    elapsed = time.perf_counter() - t
    out = Path(args.out)
    _write_masks(out / "masks", views, masks)
    io.write_json(out / "segment.json", {"dataset": str(ds.root), "timings_s": {"segment": elapsed},
                                         "views": [v.id for v in views],
                                         "foreground_px": {v.id: int(m.sum()) for v, m in zip(views, masks)}})
    _info(f"segmented {len(views)} views of {ds.name} in {elapsed:.2f} s")


def cmd_calibrate(args) -> None:
    """OUT/cameras.json: the dataset's cameras, or the rough turntable calibration; OUT/calibration.json."""
    ds = io.Dataset(args.dataset)
    seg = Path(args.silhouettes)
    sizes = view_sizes(ds)
    masks = [io.read_mask(seg / "masks" / f"{v}.png", (w, h)) for v, w, h in sizes]
    t = time.perf_counter()
    cams, info = dataset_cameras(ds, masks)
    info["elapsed_s"] = time.perf_counter() - t
    truth = ds.root / "gt" / "cameras.json"
    if info["source"] == "turntable" and truth.is_file():
        from avatar_steps.calibrate import calibration_error

        by_id = {c.id: c for c in io.read_cameras(truth)}
        pts = None
        if (ds.root / "gt" / "mesh.ply").is_file():
            pts = io.read_mesh(ds.root / "gt" / "mesh.ply")[0][::10]
        info["error"] = calibration_error(cams, [by_id[c.id] for c in cams], pts)
    io.write_cameras(seg / "cameras.json", cams)
    io.write_json(seg / "calibration.json", info)
    msg = f"cameras of {ds.name}: {info['source']}"
    if "focal_px" in info:
        msg += f", focal {info['focal_px']:.1f} px ({info['focal_source']})"
    if "error" in info:
        msg += f"; against the truth: reprojection {info['error'].get('reprojection_px_rms_mean', float('nan')):.1f} px rms"
    _info(msg)


def _write_masks(folder: Path, cams, masks) -> None:
    with io.atomic_path(folder) as tmp:
        tmp.mkdir(parents=True)
        for c, m in zip(cams, masks):
            io.write_mask(tmp / f"{c.id}.png", m)


def _check_resolution(n: int) -> None:
    if not 8 <= n <= MAX_RESOLUTION:
        raise InputError("(command line)", "--resolution", f"an integer from 8 to {MAX_RESOLUTION} (got {n}; its "
                         f"hull alone would need about {max(n, 1) ** 3 * 2 / 2 ** 30:.1f} GiB)")


def cmd_hull(args) -> None:
    """Visual hull from a segment folder (masks/ + cameras.json): hull.npz, hull_mesh.ply."""
    from avatar_steps import hull

    _check_resolution(args.resolution)
    seg = Path(args.silhouettes)
    cams_all = io.read_cameras(seg / "cameras.json")
    idx = io.select_views(len(cams_all), args.views)
    cams = [cams_all[i] for i in idx]
    masks = [io.read_mask(seg / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    for c, m in zip(cams, masks):
        require(bool(m.any()), seg / "masks" / f"{c.id}.png", "silhouette", "a non-empty silhouette")
    prior = {}
    if (seg / "segment.json").is_file():
        prior = io.read_json(seg / "segment.json").get("timings_s", {})
    t = time.perf_counter()
    h = _carve(hull, cams, masks, args)
    elapsed = time.perf_counter() - t
    _write_run(Path(args.out), cams, masks, h, {**prior, "visual_hull": elapsed}, args)
    _info(f"hull {h.grid.shape} from {len(cams)} views: {int(h.occupancy.sum())} voxels in {elapsed:.3f} s")


def _carve(hull, cams, masks, args):
    try:
        return hull.visual_hull(cams, masks, args.resolution, backend=args.backend, conservative=args.conservative,
                                margin_px=args.margin)
    except ValueError as e:
        raise InputError("(silhouettes and cameras)", "visual_hull", str(e)) from None


def _write_run(out: Path, cams, masks, h, timings, args, mesh=None) -> None:
    from avatar_steps import hull

    out.mkdir(parents=True, exist_ok=True)
    _write_masks(out / "masks", cams, masks)
    io.write_cameras(out / "cameras.json", cams)
    io.write_hull(out / "hull.npz", h.occupancy, h.grid.origin, h.grid.voxel_size,
                  backend=np.array(args.backend), conservative=np.array(bool(args.conservative)))
    v, f = mesh if mesh is not None else hull.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    io.write_ply(out / "hull_mesh.ply", v, f)
    io.write_json(out / "timings.json", {"timings_s": timings})


def _load_hull_grid(run: Path):
    from avatar_steps.hull import Grid

    occ, origin, vs = io.read_hull(run / "hull.npz")
    require(bool(occ.any()), run / "hull.npz", "occupancy", "a non-empty hull (no voxel is inside)")
    return occ, Grid(origin, vs, occ.shape)


def pose_stage(occ, grid):
    """Slices, tracking and skeleton of a hull: (slices, extra slices, skeleton or SkeletonError, times)."""
    from avatar_steps import skeleton, slicing

    t = time.perf_counter()
    occ, _ = skeleton.main_body(occ, grid.voxel_size)
    sl = slicing.track_blobs(slicing.slice_volume(occ, grid), grid.voxel_size)
    extra = slicing.reslice_discontinuities(occ, grid, sl)
    t_slices = time.perf_counter() - t
    t = time.perf_counter()
    try:
        sk = skeleton.fit_skeleton(occ, grid, sl)
    except skeleton.SkeletonError as e:
        sk = e
    return sl, extra, sk, {"slice_moments": t_slices, "fit_skeleton": time.perf_counter() - t}


def _skeleton_or_fail(sk, run: Path):
    from avatar_steps.skeleton import SkeletonError

    if isinstance(sk, SkeletonError):
        raise InputError(run / "hull.npz", f"skeleton.{sk.part}", sk.expected + "; see slices.json for what was found")
    return sk


def cmd_slices(args) -> None:
    """slices.json of a run folder: every blob of every slice, tracks and discontinuities."""
    from avatar_steps import skeleton, slicing

    run = Path(args.run)
    occ, grid = _load_hull_grid(run)
    t = time.perf_counter()
    occ, phantoms = skeleton.main_body(occ, grid.voxel_size)
    sl = slicing.track_blobs(slicing.slice_volume(occ, grid), grid.voxel_size)
    extra = slicing.reslice_discontinuities(occ, grid, sl)
    data = slicing.slices_to_json(sl, extra)
    data["phantom_parts_litres"] = phantoms
    data["elapsed_s"] = time.perf_counter() - t
    io.write_json(run / "slices.json", data)
    _info(f"{len(sl)} blobs in {len(set(sl.index.tolist()))} Y slices, {int(sl.track.max()) + 1} tracks, "
          f"{sum(1 for e in sl.events if set(e) & {'split', 'merge', 'change'})} discontinuities")


def cmd_skeleton(args) -> None:
    """skeleton.json of a run folder (HAnim joints, 18 limbs, body-part boundaries)."""
    from avatar_steps import skeleton

    run = Path(args.run)
    require((run / "slices.json").is_file(), run / "slices.json", "(file)", "slices.json from the slice_moments stage")
    occ, grid = _load_hull_grid(run)
    # The tracked slices are recomputed from the hull (deterministic, ~40 ms at 128^3)
    # rather than parsed back from slices.json, which is the report of them.
    sl, _, sk, times = pose_stage(occ, grid)
    sk = _skeleton_or_fail(sk, run)
    data = skeleton.skeleton_to_json(sk)
    data["elapsed_s"] = times["fit_skeleton"]
    io.write_json(run / "skeleton.json", data)
    _info(f"skeleton: {len(sk.joints)} joints, body {sk.height:.2f} m, facing {np.round(sk.forward, 2).tolist()}")


def cmd_figures(args) -> None:
    """The pose figures of a run folder: figures/hull_centroids.png and figures/slice_ellipses.png."""
    from avatar_steps import figures, slicing

    run = Path(args.run)
    occ, grid = _load_hull_grid(run)
    sl = slicing.slice_volume(occ, grid)
    skel = io.read_json(run / "skeleton.json") if (run / "skeleton.json").is_file() else None
    big = sl.area >= max(4e-4, grid.voxel_size ** 2)
    out = Path(args.out) if args.out else run / "figures"
    name = args.title or run.name
    with io.atomic_path(out / "hull_centroids.png") as tmp:
        figures.hull_centroids(occ, grid, sl.centroid[big], skel, tmp, title=f"{name}: hull, centroids, skeleton")
    with io.atomic_path(out / "slice_ellipses.png") as tmp:
        figures.slice_ellipses(sl.centroid[big], sl.orientation[big], sl.alpha[big], sl.beta[big], tmp,
                               title=f"{name}: slices and fitting ellipses")
    _info(f"figures in {out}")


def _reference_args(args):
    shape = None
    if getattr(args, "shape", None):
        shape = [float(x) for x in args.shape.split(",")]
        if len(shape) != 6 or not all(0 <= x <= 1 for x in shape):
            raise InputError("(command line)", "--shape", "six comma-separated values in 0..1 "
                             "(gender, age, muscle, weight, height, proportions)")
    faces = getattr(args, "faces", None)
    if faces is not None and faces < 500:
        raise InputError("(command line)", "--faces", f"at least 500 triangles (got {faces})")
    return shape, faces


def cmd_align(args) -> None:
    """aligned.ply (part label per vertex) and aligned.json (posed joints, transform) of a run folder."""
    from avatar_steps import reference

    run = Path(args.run)
    shape, faces = _reference_args(args)
    skel = io.read_json(run / "skeleton.json")
    require("joints" in skel, run / "skeleton.json", "joints", "the joints of the fit_skeleton stage")
    missing = [j for j in ("HumanoidRoot", "l_hip", "r_hip", "vl1", "head_top", "l_ankle", "r_ankle")
               if j not in skel["joints"]]
    require(not missing, run / "skeleton.json", f"joints.{missing[0] if missing else ''}", "present")
    t = time.perf_counter()
    ref = reference.make_reference(shape, faces)
    al = reference.align(ref, skel["joints"], skel.get("height_m"))
    elapsed = time.perf_counter() - t
    write_aligned(run, al, {**aligned_info(ref, al), "elapsed_s": elapsed})
    _info(f"aligned reference: {len(al.faces)} faces, scale {al.scale:.3f}")


def write_aligned(run: Path, al, info: dict) -> None:
    """aligned.ply (a part label and its colour per vertex) and aligned.json (``info``)."""
    from avatar_steps.reference import PART_COLORS

    io.write_ply(run / "aligned.ply", al.vertices, al.faces, colors=PART_COLORS[al.parts],
                 vertex_attributes={"part": al.parts.astype(np.int32)})
    io.write_json(run / "aligned.json", info)


def aligned_info(ref, al) -> dict:
    """aligned.json's content: the posed joints and the state a fit or an export starts from."""
    from avatar_steps.body import PARTS

    return {"joints": al.joints, "parts": list(PARTS), "shape": ref.shape, "faces": int(len(al.faces)),
            "scale": al.scale, "rotation": al.rotation, "translation": al.translation,
            "body_pose": al.params["body_pose"][0]}


def cmd_render_reference(args) -> None:
    """reference/<id>.npz (mask, part, depth, face, vertex) and <id>_parts.png for every view of a run."""
    from avatar_steps import reference

    run = Path(args.run)
    V, F, _, attrs = io.read_mesh(run / "aligned.ply", field="aligned reference")
    require("part" in attrs, run / "aligned.ply", "part", "a body-part label per vertex (from align_reference)")
    cams = io.read_cameras(run / "cameras.json")
    t = time.perf_counter()
    views = reference.render_views(V, F, attrs["part"].astype(np.int64), cams)
    elapsed = time.perf_counter() - t
    out = Path(args.out) if args.out else run / "reference"
    with io.atomic_path(out) as tmp:
        tmp.mkdir(parents=True)
        for c, v in zip(cams, views):
            io.write_npz(tmp / f"{c.id}.npz", mask=v.mask, part=v.part.astype(np.int8), depth=v.depth,
                                face=v.face, vertex=v.vertex)
            img = np.where(v.mask[..., None], reference.PART_COLORS[np.maximum(v.part, 0)], 0).astype(np.uint8)
            io.write_png(tmp / f"{c.id}_parts.png", img)
        io.write_json(tmp / "render.json", {"views": [c.id for c in cams], "elapsed_s": elapsed})
    _info(f"rendered the aligned reference in {len(cams)} views ({elapsed / len(cams) * 1000:.1f} ms a view)")


def reference_metrics(run: Path, ds: io.Dataset | None) -> dict:
    """Silhouette IoU of the aligned reference against the subject's masks; its joint error."""
    from avatar_steps.reference import silhouette_iou

    ref_dir = run / "reference"
    if not ref_dir.is_dir():
        return {}
    cams = io.read_cameras(run / "cameras.json")
    ious = {}
    for c in cams:
        with np.load(ref_dir / f"{c.id}.npz") as z:
            ious[c.id] = silhouette_iou(z["mask"], io.read_mask(run / "masks" / f"{c.id}.png", (c.width, c.height)))
    out = {"aligned_silhouette_iou_mean": float(np.mean(list(ious.values()))),
           "aligned_silhouette_iou_min": float(np.min(list(ious.values()))),
           "aligned_silhouette_iou": ious}
    if ds is not None and (run / "aligned.json").is_file():
        m = skeleton_metrics(ds, io.read_json(run / "aligned.json")["joints"])
        if m:
            out["aligned_mpjpe_m"] = m["mpjpe_m"]
            out["aligned_joint_errors_m"] = m["joint_errors_m"]
    return out


def cmd_reference_figure(args) -> None:
    """figures/subject_reference.png: subject and aligned reference side by side per view (figure 15)."""
    from avatar_steps import figures

    run = Path(args.run)
    ds = io.Dataset(args.dataset)
    cams = io.read_cameras(run / "cameras.json")
    subj = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    refs = [io.read_image(run / "reference" / f"{c.id}_parts.png") for c in cams]
    out = Path(args.out) if args.out else run / "figures" / "subject_reference.png"
    with io.atomic_path(out) as tmp:
        figures.side_by_side(subj, refs, [c.id for c in cams], tmp, title=args.title or "subject and aligned reference")
    _info(f"figure {out}")


def _read_aligned(run: Path):
    V, F, _, attrs = io.read_mesh(run / "aligned.ply", field="aligned reference")
    require("part" in attrs, run / "aligned.ply", "part", "a body-part label per vertex (from align_reference)")
    return V, F, attrs["part"].astype(np.int64)


def _read_reference_views(run: Path, cams):
    parts, depths = [], []
    for c in cams:
        p = run / "reference" / f"{c.id}.npz"
        require(p.is_file(), p, "(file)", "the reference rendering of this view (render_reference)")
        with np.load(p) as z:
            require(z["part"].shape == (c.height, c.width), p, "part", f"a {c.width}x{c.height} map")
            parts.append(z["part"].astype(np.int64))
            depths.append(z["depth"])
    return parts, depths


def cmd_divide(args) -> None:
    """parts/<id>.png: each subject silhouette divided into the reference's body parts (0 = off, k + 1 = part k)."""
    from avatar_steps import divide, reference

    run = Path(args.run)
    cams = io.read_cameras(run / "cameras.json")
    masks = [io.read_mask(run / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    V, F, parts = _read_aligned(run)
    hv, hf, _, _ = io.read_mesh(run / "hull_mesh.ply", field="hull mesh")
    t = time.perf_counter()
    maps = divide.subject_part_maps(cams, masks, hv, hf, divide.label_points(hv, V, parts))
    elapsed = time.perf_counter() - t
    out = Path(args.out) if args.out else run / "parts"
    with io.atomic_path(out) as tmp:
        tmp.mkdir(parents=True)
        for c, m in zip(cams, maps):
            io.write_png(tmp / f"{c.id}.png", (m.astype(np.int16) + 1).astype(np.uint8))
            io.write_png(tmp / f"{c.id}_color.png",
                         np.where((m >= 0)[..., None], reference.PART_COLORS[np.maximum(m, 0)], 0).astype(np.uint8))
        io.write_json(tmp / "divide.json", {"views": [c.id for c in cams], "elapsed_s": elapsed})
    _info(f"divided {len(cams)} silhouettes into body parts in {elapsed:.2f} s")


def read_part_maps(folder: Path, cams):
    import cv2

    maps = []
    for c in cams:
        p = folder / f"{c.id}.png"
        require(p.is_file(), p, "(file)", "a part map from divide_parts")
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        require(img is not None and img.shape == (c.height, c.width), p, "part map", f"a {c.width}x{c.height} PNG")
        maps.append(img.astype(np.int64) - 1)
    return maps


def cmd_displace(args) -> None:
    """avatar_paper.ply (the paper's mapping) and avatar_refined.ply (its outline snapped onto the
    silhouettes); avatar_paper.json names the one whose silhouettes match the masks better."""
    from avatar_steps import body, mapping
    from avatar_steps.reference import silhouette_iou, silhouettes

    run = Path(args.run)
    cams = io.read_cameras(run / "cameras.json")
    masks = [io.read_mask(run / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    V, F, parts = _read_aligned(run)
    ref_parts, ref_depths = _read_reference_views(run, cams)
    sub = read_part_maps(run / "parts", cams)
    rigid = [body.PARTS.index(p) for p in body.RIGID_PARTS] if args.smooth else []
    t = time.perf_counter()
    res = mapping.reshape_paper(V, F, cams, ref_parts, ref_depths, sub, len(body.PARTS), args.smooth, rigid, parts,
                                merge=args.merge)
    t_paper = time.perf_counter() - t
    candidates = {"paper": res.vertices}
    t = time.perf_counter()
    if args.refine > 0:
        candidates["refined"] = mapping.refine_silhouettes(res.vertices, F, cams, masks, args.refine,
                                                           rigid_parts=rigid, parts=parts)
    t_refine = time.perf_counter() - t
    scores = {}
    for name, X in candidates.items():
        if not np.all(np.isfinite(X)):
            raise InputError(run / "aligned.ply", "vertices", f"a reshaped avatar without NaN ({name} diverged)")
        scores[name] = float(np.mean([silhouette_iou(a, m) for a, m in zip(silhouettes(X, F, cams), masks)]))
    best = max(scores, key=scores.get)
    grey = np.full((len(V), 3), 200, np.uint8)
    attrs = {"part": parts.astype(np.int32), "views_seen": res.seen.astype(np.int32)}
    for name, X in candidates.items():
        io.write_ply(run / f"avatar_{name}.ply", X, F, colors=grey, vertex_attributes=attrs)
    io.write_json(run / "avatar_paper.json", {
        "method": "paper", "merge": args.merge, "smooth": args.smooth, "refine": args.refine,
        "elapsed_s": t_paper, "refine_s": t_refine, "seen_share": float((res.seen > 0).mean()),
        "silhouette_iou_mean": scores, "avatar": best})
    _info(f"avatar: {len(V)} vertices, {(res.seen > 0).mean():.1%} seen; silhouette IoU "
          + ", ".join(f"{k} {v:.3f}" for k, v in scores.items()) + f"; the better: {best}")


def read_start(run: Path) -> dict:
    """The aligned reference's state (aligned.json) a fit starts from."""
    info = io.read_json(run / "aligned.json")
    for k, shape in (("shape", (6,)), ("body_pose", (64, 3)), ("rotation", (3, 3)), ("translation", (3,))):
        a = np.asarray(info.get(k, []), float)
        require(a.shape == shape and np.all(np.isfinite(a)), run / "aligned.json", k,
                f"an array of shape {shape} (from align_reference)")
    require(isinstance(info.get("scale"), (int, float)) and info["scale"] > 0, run / "aligned.json", "scale",
            "a positive number")
    return info


def _reference_of(info: dict):
    """The decimated reference whose topology the avatar keeps, or None for the full body mesh."""
    from avatar_steps import body, reference

    if info.get("faces") and info["faces"] != len(body._rig()[2]):
        return reference.make_reference(info.get("shape"), info["faces"])
    return None


def fit_stage(cams, masks, info: dict, hull=None, ref=None, iterations: int = 12, freeform: int = 3):
    """The fit method (avatar_steps.fit) on in-memory views; (FitResult, V, F, timings, silhouette IoU)."""
    from avatar_steps import fit
    from avatar_steps.reference import silhouette_iou, silhouettes

    res, V, F, times = fit.fit_avatar(cams, masks, info, hull, ref, iterations, freeform)
    if not np.all(np.isfinite(V)):
        raise InputError("(silhouettes and cameras)", "fit", "a fitted body without NaN (the fit diverged)")
    iou = float(np.mean([silhouette_iou(a, m) for a, m in zip(silhouettes(V, F, cams), masks)]))
    return res, V, F, times, iou


def write_fit(run: Path, res, V, F, parts, extra: dict) -> None:
    """avatar_fit.ply (grey, a part label per vertex) and fit.json (the fitted body's parameters)."""
    io.write_ply(run / "avatar_fit.ply", V, F, colors=np.full((len(V), 3), 200, np.uint8),
                 vertex_attributes={"part": parts.astype(np.int32)})
    io.write_json(run / "fit.json", {
        "method": "fit", "shape": res.shape, "body_pose": res.body_pose, "similarity": res.similarity,
        "joints": res.joints, "cost": res.cost, "evaluations": res.evaluations, "rms_px": res.rms_px, **extra})


def cmd_fit(args) -> None:
    """avatar_fit.ply (the body model fitted to the silhouettes, then refined), fit.json, and
    avatar_shape.ply/.json: the avatar's shape by --method (fit, or the paper's better one)."""
    run = Path(args.run)
    info = read_start(run)
    cams = io.read_cameras(run / "cameras.json")
    masks = [io.read_mask(run / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    _, _, parts = _read_aligned(run)
    occ, origin, vs = io.read_hull(run / "hull.npz")
    ref = _reference_of(info)
    t = time.perf_counter()
    res, V, F, times, iou = fit_stage(cams, masks, info, (occ.astype(bool), origin, vs), ref, args.iterations,
                                      args.freeform)
    elapsed = time.perf_counter() - t
    require(len(V) == len(parts), run / "aligned.ply", "vertices", f"{len(V)} vertices, as the fitted body")
    write_fit(run, res, V, F, parts, {"silhouette_iou_mean": iou, "iterations": args.iterations,
                                      "freeform": args.freeform, "timings_s": times, "elapsed_s": elapsed})
    if args.method == "fit":
        source, joints = "avatar_fit.ply", res.joints
    else:
        paper = io.read_json(run / "avatar_paper.json")
        source, joints = f"avatar_{paper.get('avatar', 'paper')}.ply", io.read_json(run / "aligned.json")["joints"]
    SV, SF, SC, sattrs = io.read_mesh(run / source, field="avatar")
    io.write_ply(run / "avatar_shape.ply", SV, SF, colors=SC, vertex_attributes=sattrs)
    io.write_json(run / "avatar_shape.json", {"method": args.method, "source": source, "joints": joints})
    _info(f"fit: {res.evaluations} evaluations, rms {res.rms_px:.2f} px, silhouette IoU {iou:.3f}, phenotype "
          + ", ".join(f"{x:.2f}" for x in res.shape) + f" in {elapsed:.2f} s; avatar_shape.ply = {source}")


def cmd_color(args) -> None:
    """avatar.ply: the avatar's shape with a colour per vertex from the input images."""
    from avatar_steps import color

    run = Path(args.run)
    ds = io.Dataset(args.dataset)
    cams = io.read_cameras(run / "cameras.json")
    V, F, _, attrs = io.read_mesh(run / "avatar_shape.ply", field="avatar shape")
    masks = [io.read_mask(run / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    images = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    t = time.perf_counter()
    rgb, seen = color.vertex_colors(V, F, cams, images, masks)
    elapsed = time.perf_counter() - t
    io.write_ply(run / "avatar.ply", V, F, colors=rgb, vertex_attributes={**attrs, "colour_views": seen.astype(np.int32)})
    io.write_json(run / "color.json", {"elapsed_s": elapsed, "coloured_share": float((seen > 0).mean())})
    _info(f"coloured {len(V)} vertices from {len(cams)} views ({(seen > 0).mean():.1%} seen) in {elapsed * 1000:.0f} ms")


def cmd_export(args) -> None:
    """avatar.glb: the coloured avatar skinned to the HAnim skeleton (glTF 2.0, Y up, metres)."""
    from avatar_steps import export

    run = Path(args.run)
    V, F, C, _ = io.read_mesh(run / "avatar.ply", field="avatar")
    require(C is not None, run / "avatar.ply", "colors", "per-vertex RGB (from the color stage)")
    info = io.read_json(run / "aligned.json")
    joints = info["joints"]
    if (run / "avatar_shape.json").is_file():  # the joints of the shape the avatar has (fit or paper)
        joints = io.read_json(run / "avatar_shape.json").get("joints", joints)
    missing = [j for j in export.JOINT_ORDER if j not in joints]
    require(not missing, run / "aligned.json", f"joints.{missing[0] if missing else ''}", "present")
    ref = _reference_of(info)
    require(ref is None or len(ref.vertices) == len(V), run / "avatar.ply", "vertices",
            "the aligned reference's vertex count")
    av = skinned_avatar(V, F, C, joints, ref)
    require(av is not None, run / "avatar.ply", "vertices", "as many vertices as the reference body")
    export.write_glb(run / "avatar.glb", av)
    _info(f"avatar.glb: {len(V)} vertices, {len(av.joint_names)} joints")


def skinned_avatar(V, F, C, joints: dict, ref=None):
    """The avatar skinned to the HAnim joints (the reference body's weights), or None on a vertex mismatch."""
    from avatar_steps import export

    jn, w = export.skin_weights(*((ref.map_faces, ref.map_bary) if ref is not None else (None, None)))
    if len(jn) != len(V):
        return None
    parents = export.hanim_parents()
    names = export.JOINT_ORDER
    return export.SkinnedAvatar(V, F, C, names, np.array([joints[n] for n in names]),
                                [names.index(parents[n]) if parents[n] else -1 for n in names], jn, w)


def cmd_animate(args) -> None:
    """Pose avatar.glb (both arms raised, the left knee bent) and render it beside its rest pose."""
    from scipy.spatial.transform import Rotation

    from avatar_steps import export, figures
    from avatar_steps.cameras import turntable_cameras
    from avatar_steps.render import MeshRenderer

    path = Path(args.glb)
    require(path.is_file(), path, "(file)", "an avatar.glb from the export stage")
    try:
        av, ibm, _ = export.read_glb(path)
    except Exception as e:
        raise InputError(path, "(file)", f"a skinned glTF binary written by the export stage ({e})") from None
    rot = {
        "l_shoulder": Rotation.from_euler("z", args.arms, degrees=True).as_matrix(),
        "r_shoulder": Rotation.from_euler("z", -args.arms, degrees=True).as_matrix(),
        "l_knee": Rotation.from_euler("x", args.knee, degrees=True).as_matrix(),
        "l_hip": Rotation.from_euler("x", -args.knee / 2, degrees=True).as_matrix(),
    }
    posed, _ = export.pose_vertices(av, ibm, rot)
    c = av.vertices.mean(0)
    cams = turntable_cameras([20, 80], 3.2, 1.0, float(c[1]), 256, 512, 560.0)
    cams = [type(k)(k.id, k.width, k.height, k.K, k.R, k.R @ np.array([-c[0], 0, -c[2]]) + k.t) for k in cams]
    imgs = []
    for V in (av.vertices, posed):
        r = MeshRenderer(V, av.faces, av.colors)
        imgs.append([r.render(k, ambient=0.7).rgb for k in cams])
        r.release()
    with io.atomic_path(args.out) as tmp:
        figures.side_by_side([imgs[0][0], imgs[0][1]], [imgs[1][0], imgs[1][1]], ["front", "side"], tmp,
                             title="avatar.glb at rest and re-posed", rows=("rest", "re-posed"))
    moved = np.linalg.norm(posed - av.vertices, axis=1)
    _info(f"animated {path}: vertices moved up to {moved.max():.2f} m; {args.out}")


def image_metrics(prefix: str, V, F, colors, cams, ds: io.Dataset, masks=None) -> dict:
    """PSNR (union of both silhouettes, and the subject's pixels) and silhouette IoU of the
    coloured avatar against a dataset's views (its images, plates and true silhouettes)."""
    from avatar_steps import color
    from avatar_steps.reference import silhouette_iou
    from avatar_steps.render import MeshRenderer

    imgs = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    plates = [io.read_image(ds.background_path(c.id), (c.width, c.height)) for c in cams]
    if masks is None:
        masks = [io.read_mask(ds.root / "gt" / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    r = MeshRenderer(V, F, colors)
    union, subj, ious = [], [], []
    for c, img, plate, m in zip(cams, imgs, plates, masks):
        g = r.render(c, shade=False)
        comp = np.where(g.mask[..., None], g.rgb, plate)
        union.append(color.psnr(comp, img, g.mask | m))
        subj.append(color.psnr(comp, img, m))
        ious.append(silhouette_iou(g.mask, m))
    r.release()
    return {f"{prefix}_psnr_db": float(np.mean(union)), f"{prefix}_psnr_subject_db": float(np.mean(subj)),
            f"{prefix}_silhouette_iou": float(np.mean(ious))}


def avatar_metrics(run: Path, ds: io.Dataset | None) -> dict:
    """Surface distances to gt/mesh.ply of the aligned reference (before) and the avatar (after),
    and the avatar's silhouette IoU per view against the masks."""
    from avatar_steps import evaluate
    from avatar_steps.reference import silhouette_iou, silhouettes

    out = {}
    if not (run / "avatar.ply").is_file():
        return out
    V, F, _, _ = io.read_mesh(run / "avatar.ply", field="avatar")
    cams = io.read_cameras(run / "cameras.json")
    ious = {c.id: silhouette_iou(a, io.read_mask(run / "masks" / f"{c.id}.png", (c.width, c.height)))
            for c, a in zip(cams, silhouettes(V, F, cams))}
    out.update({"silhouette_iou_min": float(min(ious.values())), "silhouette_iou_mean": float(np.mean(list(ious.values()))),
                "silhouette_iou": ious})
    gt = None if ds is None else ds.root / "gt" / "mesh.ply"
    if gt is not None and gt.is_file():
        gv, gf, _, _ = io.read_mesh(gt, field="ground truth")
        out.update(evaluate.surface_metrics(V, F, gv, gf))
        for name, prefix in (("aligned.ply", "aligned"), ("avatar_paper.ply", "paper"), ("avatar_refined.ply", "refined"),
                             ("avatar_fit.ply", "fit")):
            if (run / name).is_file():
                av, af, _, _ = io.read_mesh(run / name)
                out.update({f"{prefix}_{k}": v for k, v in evaluate.surface_metrics(av, af, gv, gf).items()})
    if (run / "avatar_shape.json").is_file():
        out["method"] = io.read_json(run / "avatar_shape.json").get("method", "")
    if ds is not None and (ds.root / "gt" / "joints.json").is_file() and (run / "fit.json").is_file():
        out["fit_mpjpe_m"] = skeleton_metrics(ds, io.read_json(run / "fit.json")["joints"]).get("mpjpe_m")
    _, _, C, _ = io.read_mesh(run / "avatar.ply")
    if C is not None and ds is not None and all(ds.background_path(c.id) for c in cams):
        masks = [io.read_mask(run / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
        out.update(image_metrics("input", V, F, C, cams, ds, masks))
    return out


def cmd_avatar_figures(args) -> None:
    """figures/parts_pair.png (figure 10), figures/avatar.png (figure 16), figures/error_map.png."""
    from avatar_steps import evaluate, figures, reference
    from avatar_steps.render import MeshRenderer

    run = Path(args.run)
    ds = io.Dataset(args.dataset)
    cams = io.read_cameras(run / "cameras.json")
    out = Path(args.out) if args.out else run / "figures"
    name = args.title or run.name
    sub = read_part_maps(run / "parts", cams)
    ref_parts, _ = _read_reference_views(run, cams)
    col = lambda m: np.where((m >= 0)[..., None], reference.PART_COLORS[np.maximum(m, 0)], 0).astype(np.uint8)  # noqa: E731
    with io.atomic_path(out / "parts_pair.png") as tmp:
        figures.side_by_side([col(m) for m in sub], [col(m) for m in ref_parts], [c.id for c in cams], tmp,
                             title=f"{name}: subject (top) and reference (bottom) divided into body parts")
    V, F, _, _ = io.read_mesh(run / "avatar.ply", field="avatar")
    r = MeshRenderer(V, F, np.full((len(V), 3), 0.8))
    shaded = [r.render(c).rgb for c in cams]
    subj = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    masks = [io.read_mask(run / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    with io.atomic_path(out / "input_views.png") as tmp:
        figures.side_by_side(subj, [np.where(m[..., None], im, 255).astype(np.uint8) for im, m in zip(subj, masks)],
                             [c.id for c in cams], tmp, title=f"{name}: the input views and their segmented silhouettes",
                             rows=("input", "segmented"))
    with io.atomic_path(out / "avatar.png") as tmp:
        figures.side_by_side(subj, shaded, [c.id for c in cams], tmp, title=f"{name}: subject and reconstructed avatar",
                             rows=("subject", "avatar"))
    gt = ds.root / "gt" / "mesh.ply"
    if gt.is_file():
        gv, gf, _, _ = io.read_mesh(gt)
        d = evaluate._distance_to(gv, gf, V)
        with io.atomic_path(out / "error_map.png") as tmp:
            figures.error_map(V, F, d, cams, tmp, title=f"{name}: avatar, distance to the truth")
    _info(f"figures in {out}")


def cmd_evaluate(args) -> None:
    """metrics.json of a run folder against the dataset's gt/ (timings only when there is none)."""
    run = Path(args.run)
    ds = io.Dataset(args.dataset)
    if (run / "FAILED.json").is_file():
        failed = io.read_json(run / "FAILED.json")
        metrics = {"failed": failed.get("error"), "failed_stage": failed.get("stage")}
        try:
            occ, origin, vs = io.read_hull(run / "hull.npz")
            metrics.update(evaluate_run(ds, occ, origin, vs))
        except InputError:
            pass
        metrics["timings_s"] = {}
        io.write_json(args.out or run / "metrics.json", metrics)
        _info(f"metrics of a failed run ({failed.get('stage')}): {failed.get('error')}")
        return
    occ, origin, vs = io.read_hull(run / "hull.npz")
    timings = io.read_json(run / "timings.json").get("timings_s", {}) if (run / "timings.json").is_file() else {}
    for name, stage in (("slices.json", "slice_moments"), ("skeleton.json", "fit_skeleton")):
        if (run / name).is_file():
            timings[stage] = io.read_json(run / name).get("elapsed_s")
    t = time.perf_counter()
    metrics = evaluate_run(ds, occ, origin, vs)
    if (run / "skeleton.json").is_file():
        metrics.update(skeleton_metrics(ds, io.read_json(run / "skeleton.json")["joints"]))
    metrics.update(reference_metrics(run, ds))
    metrics.update(avatar_metrics(run, ds))
    truth = ds.root / "gt" / "cameras.json"
    if not (ds.root / "cameras.json").is_file() and truth.is_file():
        from avatar_steps.calibrate import calibration_error

        used = io.read_cameras(run / "cameras.json")
        by_id = {c.id: c for c in io.read_cameras(truth)}
        pts = io.read_mesh(ds.root / "gt" / "mesh.ply")[0][::10] if (ds.root / "gt" / "mesh.ply").is_file() else None
        err = calibration_error(used, [by_id[c.id] for c in used], pts)
        metrics.update({"calibration_rotation_deg_max": err["rotation_deg_max"], "calibration_centre_m_max": err["centre_m_max"],
                        "calibration_focal_rel_max": err["focal_rel_max"]})
        if "reprojection_px_rms_mean" in err:
            metrics["calibration_reprojection_px"] = err["reprojection_px_rms_mean"]
    if args.heldout and (run / "avatar.ply").is_file():
        held = io.Dataset(args.heldout)
        V, F, C, _ = io.read_mesh(run / "avatar.ply")
        # Held-out views are judged with their true cameras (gt/ of a captured-style set).
        truth = held.root / "gt" / "cameras.json"
        held_cams = held.cameras() if (held.root / "cameras.json").is_file() else io.read_cameras(truth)
        m = image_metrics("heldout", V, F, C, held_cams, held)
        metrics.update({"heldout_psnr_db": m["heldout_psnr_db"], "heldout_psnr_subject_db": m["heldout_psnr_subject_db"],
                        "heldout_silhouette_iou": m["heldout_silhouette_iou"], "heldout_views": len(held.view_ids)})
    for name, stage in (("aligned.json", "align_reference"), ("reference/render.json", "render_reference"),
                        ("parts/divide.json", "divide_parts"), ("avatar_paper.json", "displace"),
                        ("fit.json", "fit_body"), ("color.json", "color")):
        if (run / name).is_file():
            timings[stage] = io.read_json(run / name).get("elapsed_s")
    timings["evaluate"] = time.perf_counter() - t
    metrics["timings_s"] = timings
    metrics["views"] = len(io.read_cameras(run / "cameras.json"))
    metrics["resolution"] = args.resolution if args.resolution else None
    io.write_json(args.out or run / "metrics.json", metrics)
    _info(_summary(metrics))


def evaluate_run(ds: io.Dataset, occ, origin, vs) -> dict:
    from avatar_steps import evaluate
    from avatar_steps.hull import Grid

    gt_mesh = ds.root / "gt" / "mesh.ply"
    if not gt_mesh.is_file():
        return {}
    import trimesh

    m = trimesh.load(gt_mesh, process=False)
    grid = Grid(np.asarray(origin), float(vs), occ.shape)
    truth = evaluate.voxelize_mesh(m.vertices, m.faces, grid)
    return evaluate.hull_scores(occ, truth)


def skeleton_metrics(ds: io.Dataset, joints: dict) -> dict:
    """``mpjpe_m`` over the 14 evaluation joints and ``joint_errors_m`` against gt/joints.json."""
    from avatar_steps.skeleton import EVAL_JOINTS, joint_errors

    p = ds.root / "gt" / "joints.json"
    if not p.is_file():
        return {}
    truth = io.read_json(p)["joints"]
    errs = joint_errors(joints, truth, EVAL_JOINTS)
    return {"mpjpe_m": float(np.mean(list(errs.values()))), "joint_errors_m": errs}


def _summary(m: dict) -> str:
    keys = [k for k in ("hull_iou", "hull_gt_covered", "mpjpe_m", "surface_mean_m", "silhouette_iou_mean") if k in m]
    return "metrics: " + ", ".join(f"{k}={m[k]:.4f}" for k in keys) if keys else "metrics: no ground truth"


@dataclass
class Reconstruction:
    """Everything one in-process run of the pipeline makes (see :func:`run_pipeline`)."""

    cameras: list
    masks: list
    hull: object                 # hull.Hull
    hull_mesh: tuple             # (vertices, faces)
    slices: list
    extra: list
    skeleton: object             # skeleton.Skeleton
    aligned: object = None       # reference.Aligned
    aligned_info: dict | None = None  # aligned.json's content
    reference: object = None     # the decimated reference, or None
    paper: np.ndarray | None = None     # the paper's mapping (vertices)
    fit: object = None           # fit.FitResult
    fit_vertices: np.ndarray | None = None
    vertices: np.ndarray | None = None  # the avatar's shape
    colors: np.ndarray | None = None
    joints: dict | None = None          # the avatar's skeleton (of the fit, or the aligned reference)
    glb: object = None           # export.SkinnedAvatar
    timings: dict = field(default_factory=dict)


def run_pipeline(ds: io.Dataset, args, avatar: bool = True) -> Reconstruction:
    """The whole pipeline on one dataset in one process, files untouched (the CLI writes them).

    Images are decoded once, the GL context and the body model are made once per process.
    ``args`` carries the command line's options (resolution, views, backend, conservative,
    margin, threshold, method, refine, smooth, shape, faces, iterations, freeform).
    """
    from types import SimpleNamespace

    from avatar_steps import body, color, divide, hull, mapping, reference, skeleton

    timings = {}
    t = time.perf_counter()
    views = [SimpleNamespace(id=v, width=w, height=h) for v, w, h in view_sizes(ds)]
    images = []
    all_masks = segment_views(ds, views, _segment_params(args), images)
    timings["segment"] = time.perf_counter() - t
    t = time.perf_counter()
    cams_all, _ = dataset_cameras(ds, all_masks)
    timings["calibrate"] = time.perf_counter() - t
    idx = io.select_views(len(cams_all), args.views)
    cams = [cams_all[i] for i in idx]
    masks = [all_masks[i] for i in idx]
    images = [images[i] for i in idx]
    t = time.perf_counter()
    h = _carve(hull, cams, masks, args)
    timings["visual_hull"] = time.perf_counter() - t
    t = time.perf_counter()
    hmesh = hull.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    timings["hull_mesh"] = time.perf_counter() - t
    sl, extra, sk, times = pose_stage(h.occupancy, h.grid)
    timings.update(times)
    rec = Reconstruction(cams, masks, h, hmesh, sl, extra, sk, timings=timings)
    if not avatar or isinstance(sk, Exception):
        return rec
    t = time.perf_counter()
    shape, faces = _reference_args(args)
    ref = reference.make_reference(shape, faces)
    skj = skeleton.skeleton_to_json(sk)
    al = reference.align(ref, skj["joints"], skj.get("height_m"))
    rec.aligned, rec.reference = al, (ref if ref.map_faces is not None else None)
    rec.aligned_info = aligned_info(ref, al)
    timings["align_reference"] = time.perf_counter() - t
    F, parts = al.faces, al.parts
    if args.method == "paper" or args.refine:
        t = time.perf_counter()
        ref_views = reference.render_views(al.vertices, F, parts, cams, nearest=False)
        timings["render_reference"] = time.perf_counter() - t
        t = time.perf_counter()
        sub = divide.subject_part_maps(cams, masks, hmesh[0], hmesh[1], divide.label_points(hmesh[0], al.vertices, parts))
        timings["divide_parts"] = time.perf_counter() - t
        t = time.perf_counter()
        rigid = [body.PARTS.index(p) for p in body.RIGID_PARTS] if args.smooth else []
        rec.paper = mapping.reshape_paper(al.vertices, F, cams, [v.part for v in ref_views], [v.depth for v in ref_views],
                                          sub, len(body.PARTS), args.smooth, rigid, parts).vertices
        if args.refine:
            rec.paper = mapping.refine_silhouettes(rec.paper, F, cams, masks, args.refine, rigid_parts=rigid, parts=parts)
        timings["displace"] = time.perf_counter() - t
        rec.vertices, rec.joints = rec.paper, al.joints
    if args.method == "fit":
        t = time.perf_counter()
        res, V, _, times, _ = fit_stage(cams, masks, rec.aligned_info, (h.occupancy, h.grid.origin, h.grid.voxel_size),
                                        rec.reference, args.iterations, args.freeform)
        timings["fit_body"] = time.perf_counter() - t
        rec.fit, rec.fit_vertices, rec.vertices, rec.joints = res, V, V, res.joints
    t = time.perf_counter()
    rec.colors, _ = color.vertex_colors(rec.vertices, F, cams, images, masks)
    timings["color"] = time.perf_counter() - t
    t = time.perf_counter()
    rec.glb = skinned_avatar(rec.vertices, F, rec.colors, rec.joints, rec.reference)
    timings["export"] = time.perf_counter() - t
    return rec


def cmd_reconstruct(args) -> None:
    """The whole pipeline in one process: masks, hull, slices, skeleton, aligned reference, the
    avatar (paper's mapping or fit), its colour and glTF, and metrics, into OUT (CONVENTIONS.md)."""
    from avatar_steps import export
    from avatar_steps import skeleton as skeleton_mod
    from avatar_steps import slicing

    _check_resolution(args.resolution)
    ds = io.Dataset(args.dataset)
    out = Path(args.out)
    rec = run_pipeline(ds, args, avatar=not args.no_avatar)
    cams, h, timings = rec.cameras, rec.hull, rec.timings
    t = time.perf_counter()
    _write_run(out, cams, rec.masks, h, timings, args, rec.hull_mesh)
    io.write_json(out / "slices.json", {**slicing.slices_to_json(rec.slices, rec.extra),
                                        "elapsed_s": timings["slice_moments"]})
    sk = _skeleton_or_fail(rec.skeleton, out)
    io.write_json(out / "skeleton.json", {**skeleton_mod.skeleton_to_json(sk), "elapsed_s": timings["fit_skeleton"]})
    if rec.aligned is not None:
        al = rec.aligned
        attrs = {"part": al.parts.astype(np.int32)}
        write_aligned(out, al, rec.aligned_info)
        if rec.paper is not None:
            io.write_ply(out / "avatar_paper.ply", rec.paper, al.faces, colors=np.full((len(al.vertices), 3), 200, np.uint8),
                         vertex_attributes=attrs)
        if rec.fit is not None:
            write_fit(out, rec.fit, rec.fit_vertices, al.faces, al.parts, {"timings_s": {"fit_body": timings["fit_body"]}})
        io.write_ply(out / "avatar.ply", rec.vertices, al.faces, colors=rec.colors, vertex_attributes=attrs)
        io.write_json(out / "avatar_shape.json", {"method": args.method, "joints": rec.joints})
        export.write_glb(out / "avatar.glb", rec.glb)
    timings["write"] = time.perf_counter() - t
    t = time.perf_counter()
    metrics = evaluate_run(ds, h.occupancy, h.grid.origin, h.grid.voxel_size)
    metrics.update(skeleton_metrics(ds, skeleton_mod.skeleton_to_json(sk)["joints"]))
    if rec.aligned is not None:
        metrics.update(avatar_metrics(out, ds))
    timings["evaluate"] = time.perf_counter() - t
    metrics.update({"timings_s": timings, "views": len(cams), "resolution": args.resolution, "method": args.method})
    io.write_json(out / "metrics.json", metrics)
    _info(f"{ds.name}: {len(cams)} views, {args.resolution}^3 -> {out}; " + _summary(metrics))


def cmd_aggregate(args) -> None:
    """summary.csv / summary.md, paper_table.md and the plots of many runs' metrics.json."""
    from avatar_steps import aggregate

    rows = []
    pat = re.compile(r"(?P<dataset>[^/]+)/v(?P<views>\d+)_r(?P<resolution>\d+)/metrics\.json$")
    it = args.metrics
    try:
        from tqdm import tqdm

        it = tqdm(args.metrics, desc="aggregate", unit="run", file=sys.stderr, mininterval=0.5)
    except ImportError:  # pragma: no cover
        pass
    for p in it:
        m = pat.search(Path(p).as_posix())
        require(m is not None, p, "(path)", "a run's metrics.json under DATASET/vVIEWS_rRESOLUTION/")
        rows.append(aggregate.row_of(m["dataset"], int(m["views"]), int(m["resolution"]), io.read_json(p)))
    rows.sort(key=lambda r: (r["dataset"], r["views"], r["resolution"]))
    out = Path(args.out)
    aggregate.write_table(rows, out / "summary.csv", out / "summary.md")
    aggregate.paper_table(rows, out / "paper_table.md")
    aggregate.plots(rows, out / "plots")
    _info(f"aggregated {len(rows)} runs into {out}")


def cmd_check(args) -> None:
    """Is the input set good enough to reconstruct? Prints the verdict and its reasons (one line
    each), writes them as JSON (--out); exit status 3 when unusable (0 with --no-fail)."""
    from avatar_steps import check

    _check_resolution(args.resolution)
    t = time.perf_counter()
    res = check.check_folder(args.dataset, args.views, args.resolution, args.margin, args.threshold)
    res.summary["elapsed_s"] = time.perf_counter() - t
    if args.out:
        io.write_json(args.out, {"dataset": str(args.dataset), **res.to_json()})
    print("\n".join(res.lines()), flush=True)
    if res.verdict == "unusable" and not args.no_fail:
        raise SystemExit(3)


def cmd_validate_config(args) -> None:
    """Check a workflow config against workflow/schemas/config.schema.yaml."""
    data = io.read_yaml(args.config)
    io.validate(data, "config.schema.yaml", args.config)
    _info(f"{args.config}: valid")


# ---------------------------------------------------------------- parser
def _info(msg: str) -> None:
    print(msg, file=sys.stderr)


def _add_hull_args(p):
    p.add_argument("--resolution", type=int, default=128, help="voxels along the box's longest side (8..1024)")
    p.add_argument("--views", type=int, default=None, help="use K views taken evenly (default: all)")
    p.add_argument("--backend", choices=["octree", "cpu", "gl"], default="octree",
                   help="hull carving: coarse-to-fine octree (default; the plane sweep's voxels), the paper's plane "
                        "sweep on the CPU (OpenCV) or through moderngl")
    p.add_argument("--conservative", action="store_true", help="test whole voxel footprints (hull contains the subject)")
    p.add_argument("--margin", type=int, default=0,
                   help="grow the silhouettes by N pixels before carving (for a rough calibration)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m avatar_steps", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("render", help="render a synthetic dataset from a spec")
    p.add_argument("spec")
    p.add_argument("out")
    p.add_argument("--heldout", action="store_true",
                   help="render the views halfway between the spec's own (views no reconstruction sees)")
    p.add_argument("--member", type=int, default=None, help="the subject of a population spec")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("segment", help="silhouettes of every view by background subtraction")
    p.add_argument("dataset")
    p.add_argument("out")
    p.add_argument("--threshold", type=float, default=None, help="colour difference threshold (Lab units)")
    p.set_defaults(func=cmd_segment)

    p = sub.add_parser("calibrate", help="cameras.json of a dataset: given, or from its turntable block")
    p.add_argument("dataset")
    p.add_argument("silhouettes", help="the segment folder (masks/); cameras.json is written there")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("hull", help="visual hull by the plane sweep")
    p.add_argument("silhouettes", help="a segment folder: masks/ and cameras.json")
    p.add_argument("out", help="the run folder to write")
    _add_hull_args(p)
    p.set_defaults(func=cmd_hull)

    p = sub.add_parser("slices", help="slices.json: blobs, moments, tracks of the hull's slices")
    p.add_argument("run", help="a run folder with hull.npz")
    p.set_defaults(func=cmd_slices)

    p = sub.add_parser("skeleton", help="skeleton.json: the 18-limb HAnim skeleton fitted to the hull")
    p.add_argument("run", help="a run folder with hull.npz and slices.json")
    p.set_defaults(func=cmd_skeleton)

    p = sub.add_parser("figures", help="pose figures (the paper's figures 14 and 6) as PNG")
    p.add_argument("run")
    p.add_argument("--out", default=None, help="folder (default RUN/figures)")
    p.add_argument("--title", default=None)
    p.set_defaults(func=cmd_figures)

    p = sub.add_parser("align", help="aligned.ply: the reference body posed and scaled to skeleton.json")
    p.add_argument("run")
    p.add_argument("--shape", default=None, help="reference phenotype: 6 comma-separated values 0..1")
    p.add_argument("--faces", type=int, default=None, help="decimate the reference to about N triangles")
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

    p = sub.add_parser("divide", help="the subject's silhouettes divided into body parts (parts/<id>.png)")
    p.add_argument("run")
    p.add_argument("--out", default=None)
    p.set_defaults(func=cmd_divide)

    p = sub.add_parser("displace", help="the avatar: the reference reshaped by the 2D body-part mapping")
    p.add_argument("run")
    p.add_argument("--merge", choices=["mean", "lsq"], default="mean",
                   help="merge of the views: the paper's mean, or least squares on the planes normal to the sight")
    p.add_argument("--refine", type=int, default=4,
                   help="iterations snapping the outline onto the silhouettes after the mapping (0: none)")
    p.add_argument("--smooth", type=int, default=10,
                   help="Laplacian smoothing steps of the merged displacement, hands and feet moved as a whole "
                        "(0: the paper's plain mean, every vertex on its own)")
    p.set_defaults(func=cmd_displace)

    p = sub.add_parser("fit", help="the avatar by the fit method: the body model fitted to the silhouettes")
    p.add_argument("run")
    p.add_argument("--method", choices=["fit", "paper"], default="fit",
                   help="which avatar becomes avatar_shape.ply: the fitted body (default; the lower surface "
                        "error on every synthetic set) or the paper's mapping (the better of paper and refined)")
    p.add_argument("--iterations", type=int, default=12, help="Levenberg-Marquardt iterations of the body fit")
    p.add_argument("--freeform", type=int, default=3,
                   help="iterations of the free-form refinement (Laplacian-regularised, inside the hull; 0: none)")
    p.set_defaults(func=cmd_fit)

    p = sub.add_parser("avatar-figures", help="figures 10 and 16 and the error map of a run")
    p.add_argument("dataset")
    p.add_argument("run")
    p.add_argument("--out", default=None)
    p.add_argument("--title", default=None)
    p.set_defaults(func=cmd_avatar_figures)

    p = sub.add_parser("evaluate", help="metrics.json of a run folder against gt/")
    p.add_argument("dataset")
    p.add_argument("run")
    p.add_argument("--out", default=None)
    p.add_argument("--resolution", type=int, default=None)
    p.add_argument("--heldout", default=None, help="a dataset of views the reconstruction never saw")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("color", help="avatar.ply: per-vertex colour from the input images")
    p.add_argument("dataset")
    p.add_argument("run")
    p.set_defaults(func=cmd_color)

    p = sub.add_parser("export", help="avatar.glb: the skinned, coloured avatar (glTF 2.0)")
    p.add_argument("run")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("animate", help="re-pose avatar.glb (arms raised, a knee bent) and render it")
    p.add_argument("glb")
    p.add_argument("out")
    p.add_argument("--arms", type=float, default=80.0, help="degrees both arms are raised")
    p.add_argument("--knee", type=float, default=60.0, help="degrees the left knee is bent")
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser("reconstruct", help="the whole pipeline in one process")
    p.add_argument("dataset")
    p.add_argument("out")
    _add_hull_args(p)
    p.add_argument("--threshold", type=float, default=None)
    p.add_argument("--method", choices=["paper", "fit"], default="fit",
                   help="the avatar's shape: the body fitted to the silhouettes (default) or the paper's mapping")
    p.add_argument("--refine", type=int, default=0, help="silhouette refinement iterations after the paper's mapping")
    p.add_argument("--smooth", type=int, default=10, help="smoothing of the paper's merged displacement (0: plain mean)")
    p.add_argument("--shape", default=None, help="the reference's phenotype: six comma-separated values in 0..1")
    p.add_argument("--faces", type=int, default=None, help="decimate the reference to about this many triangles")
    p.add_argument("--iterations", type=int, default=12, help="Levenberg-Marquardt iterations of the fit")
    p.add_argument("--freeform", type=int, default=3, help="free-form refinement iterations of the fit (0: none)")
    p.add_argument("--no-avatar", action="store_true", help="stop after the skeleton (hull, slices, skeleton, metrics)")
    p.set_defaults(func=cmd_reconstruct)

    p = sub.add_parser("aggregate", help="one table and the plots of many runs' metrics.json")
    p.add_argument("out", help="folder for summary.csv, summary.md, paper_table.md and plots/")
    p.add_argument("metrics", nargs="+")
    p.set_defaults(func=cmd_aggregate)

    p = sub.add_parser("guard", help="run a stage so that a refusal stops only its run (sweeps)")
    p.add_argument("--run", required=True)
    p.add_argument("--outputs", nargs="*", default=[])
    p.add_argument("command", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_guard)

    p = sub.add_parser("check", help="the input check: good, doubtful or unusable, with the reasons")
    p.add_argument("dataset")
    p.add_argument("--views", type=int, default=None, help="check K views taken evenly (default: all)")
    p.add_argument("--out", default=None, help="write the verdict, reasons and per-view numbers as JSON")
    p.add_argument("--resolution", type=int, default=128, help="voxels of the check's hulls along the longest side")
    p.add_argument("--margin", type=int, default=0, help="grow the silhouettes by N pixels before carving, as the "
                   "hull stage does for a rough calibration")
    p.add_argument("--threshold", type=float, default=None, help="segmentation threshold (Lab units)")
    p.add_argument("--no-fail", action="store_true", help="exit 0 even when the set is unusable (workflows)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("validate-config", help="check a workflow config against its schema")
    p.add_argument("config")
    p.set_defaults(func=cmd_validate_config)
    return ap


def cmd_guard(args) -> None:
    """Run a stage of one run, but let a refusal stop only that run (sweeps, keep_failed).

    When the run already failed (RUN/FAILED.json), or the stage refuses its input, the stage's
    outputs are stood in for (JSON files say {"failed": ...}, folders hold a FAILED.json, other
    files are empty) and the command succeeds; the first refusal is kept in RUN/FAILED.json.
    """
    run = Path(args.run)
    marker = run / "FAILED.json"
    cmd = list(args.command)
    if cmd and cmd[0] == "--":
        cmd = cmd[1:]
    if marker.is_file():
        msg = io.read_json(marker).get("error", "an earlier stage failed")
        _info(f"skipped: {msg}")
    else:
        import contextlib
        import io as _io

        err = _io.StringIO()
        with contextlib.redirect_stderr(err):
            rc = main(cmd)
        sys.stderr.write(err.getvalue())
        if rc == 0:
            return
        lines = [l for l in err.getvalue().strip().splitlines() if l.startswith("error:")]
        msg = lines[-1][len("error: "):] if lines else f"{cmd[0]} failed"
        io.write_json(marker, {"stage": cmd[0], "error": msg})
    for o in args.outputs:
        p = Path(o)
        if p.exists():
            continue
        if p.suffix == ".json":
            io.write_json(p, {"failed": msg})
        elif p.suffix == "":
            p.mkdir(parents=True, exist_ok=True)
            io.write_json(p / "FAILED.json", {"failed": msg})
        else:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(b"")


def main(argv=None) -> int:
    import warnings

    # Library warnings (a glTF reader's, a deprecation) would break the one-line error contract.
    warnings.filterwarnings("ignore")
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0

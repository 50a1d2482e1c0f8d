"""Commands of the evaluation: a run's metrics.json against gt/, and the aggregate of many runs.

The metric names and units are listed in ``docs/conventions.md``.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np

from avatar_steps import aggregate, calibrate, color, evaluate, io, reference, skeleton
from avatar_steps import hull as hull_mod
from avatar_steps import runfolder as rf
from avatar_steps.dataset import Dataset, check_ground_truth
from avatar_steps.errors import InputError, require
from avatar_steps.steps import check_output, info, setting

# Surface metrics of every avatar a run folder may hold, by metric prefix.
SURFACES = ((rf.ALIGNED, "aligned"), (rf.AVATAR_PAPER, "paper"), (rf.AVATAR_REFINED, "refined"), (rf.AVATAR_FIT, "fit"))
# The elapsed time each stage records in its own file, by stage name.
STAGE_TIMES = (
    (rf.ALIGNED_INFO, "align_reference"),
    (rf.REFERENCE_INFO, "render_reference"),
    (rf.PARTS_INFO, "divide_parts"),
    (rf.PAPER_INFO, "displace"),
    (rf.FIT_INFO, "fit_body"),
    (rf.COLOR_INFO, "color"),
)


def hull_metrics(ds: Dataset, occ, origin, vs) -> dict:
    """The hull's IoU and coverage against gt/mesh.ply voxelised on the same grid (none without it)."""
    gt_mesh = ds.root / "gt" / "mesh.ply"
    if not gt_mesh.is_file():
        return {}
    gv, gf, _, _ = io.read_mesh(gt_mesh, field="ground truth")
    grid = hull_mod.Grid(np.asarray(origin), float(vs), occ.shape)
    truth = evaluate.voxelize_mesh(gv, gf, grid, truth=True)
    return evaluate.hull_scores(occ, truth)


def hull_surface_metrics(run: Path, ds: Dataset | None) -> dict:
    """``hull_surface_mean_m``, ``hull_surface_p95_m``: the hull's own surface (hull_mesh.ply)
    against gt/mesh.ply, the baseline an avatar must beat (none without either)."""
    gt = None if ds is None else ds.root / "gt" / "mesh.ply"
    if gt is None or not gt.is_file() or not (run / rf.HULL_MESH).is_file():
        return {}
    hv, hf, _, _ = io.read_mesh(run / rf.HULL_MESH, field="hull mesh")
    gv, gf, _, _ = io.read_mesh(gt, field="ground truth")
    return evaluate.hull_surface_metrics(hv, hf, gv, gf)


def body_metrics(run: Path, ds: Dataset | None) -> dict:
    """Where gt/body.ply holds the body under the clothes: the estimate of it (avatar_body.ply,
    :mod:`avatar_steps.underbody`) against it, ``body_surface_mean_m`` and ``_p95_m``, and its joints
    against gt/joints.json, ``body_mpjpe_m`` (the same as ``fit_mpjpe_m``)."""
    gt = None if ds is None else ds.root / "gt" / "body.ply"
    if gt is None or not gt.is_file() or not (run / rf.AVATAR_BODY).is_file():
        return {}
    bv, bf, _, _ = io.read_mesh(gt, field="ground truth body")
    av, af, _, _ = io.read_mesh(run / rf.AVATAR_BODY, field="fitted body")
    m = evaluate.surface_metrics(av, af, bv, bf)
    out = {"body_surface_mean_m": m["surface_mean_m"], "body_surface_p95_m": m["surface_p95_m"]}
    if (ds.root / "gt" / "joints.json").is_file() and (run / rf.FIT_INFO).is_file():
        out["body_mpjpe_m"] = skeleton_metrics(ds, io.read_json(run / rf.FIT_INFO)["joints"]).get("mpjpe_m")
    return out


def pose_metrics(ds: Dataset, sk: dict) -> dict:
    """The skeleton's joint errors (:func:`skeleton_metrics`), where the pose came from
    (``pose_source``: ``skeleton``, ``refined`` or ``search``), the slices' own joints' error where
    the body model moved them (``read_mpjpe_m``) and, after a search, its winner's silhouette IoU."""
    out = skeleton_metrics(ds, sk["joints"])
    p = ds.root / "gt" / "joints.json"
    if p.is_file():  # a skeleton whose left and right are swapped is worse than a refusal
        out["swapped_limbs"] = evaluate.swapped_limbs(sk["joints"], io.read_json(p)["joints"])
    out["pose_source"] = sk.get("source", "skeleton")
    if "silhouette_agreement" in sk:
        out["pose_agreement_iou"] = sk["silhouette_agreement"]
    if "read_joints" in sk and "mpjpe_m" in out:
        out["read_mpjpe_m"] = skeleton_metrics(ds, sk["read_joints"])["mpjpe_m"]
    if "search" in sk:
        out["pose_search_iou"] = sk["search"]["silhouette_iou"]
    return out


def skeleton_metrics(ds: Dataset, joints: dict) -> dict:
    """``mpjpe_m`` over the 14 evaluation joints and ``joint_errors_m`` against gt/joints.json."""
    p = ds.root / "gt" / "joints.json"
    if not p.is_file():
        return {}
    truth = io.read_json(p)["joints"]
    errs = skeleton.joint_errors(joints, truth, skeleton.EVAL_JOINTS)
    return {"mpjpe_m": float(np.mean(list(errs.values()))), "joint_errors_m": errs}


def reference_metrics(run: Path, ds: Dataset | None) -> dict:
    """Silhouette IoU of the aligned reference against the subject's masks; its joint error."""
    if not (run / rf.REFERENCE).is_dir():
        return {}
    cams = rf.read_cameras(run)
    ious = {
        c.id: reference.silhouette_iou(a, m)
        for c, a, m in zip(cams, rf.read_reference_masks(run, cams), rf.read_masks(run, cams))
    }
    out = {
        "aligned_silhouette_iou_mean": float(np.mean(list(ious.values()))),
        "aligned_silhouette_iou_min": float(np.min(list(ious.values()))),
        "aligned_silhouette_iou": ious,
    }
    if ds is not None and (run / rf.ALIGNED_INFO).is_file():
        m = skeleton_metrics(ds, io.read_json(run / rf.ALIGNED_INFO)["joints"])
        if m:
            out["aligned_mpjpe_m"] = m["mpjpe_m"]
            out["aligned_joint_errors_m"] = m["joint_errors_m"]
    return out


def image_metrics(prefix: str, V, F, colors, cams, ds: Dataset, masks=None) -> dict:
    """PSNR (union of both silhouettes, and the subject's pixels) and silhouette IoU of the
    coloured avatar against a dataset's views (its images, plates and true silhouettes)."""
    imgs = [io.read_image(ds.image_path(c.id), (c.width, c.height)) for c in cams]
    plates = [io.read_image(ds.background_path(c.id), (c.width, c.height)) for c in cams]
    if masks is None:
        masks = [io.read_mask(ds.root / "gt" / "masks" / f"{c.id}.png", (c.width, c.height)) for c in cams]
    union, subj, ious = zip(*color.compare_views(V, F, colors, cams, imgs, plates, masks))
    return {
        f"{prefix}_psnr_db": float(np.mean(union)),
        f"{prefix}_psnr_subject_db": float(np.mean(subj)),
        f"{prefix}_silhouette_iou": float(np.mean(ious)),
    }


def avatar_metrics(run: Path, ds: Dataset | None) -> dict:
    """Surface distances to gt/mesh.ply of the aligned reference (before) and the avatar (after),
    and the avatar's silhouette IoU per view against the masks."""
    out = {}
    if not (run / rf.AVATAR).is_file():
        return out
    V, F, C, _ = io.read_mesh(run / rf.AVATAR, field="avatar")
    cams = rf.read_cameras(run)
    masks = rf.read_masks(run, cams)
    ious = {c.id: reference.silhouette_iou(a, m) for c, a, m in zip(cams, reference.silhouettes(V, F, cams), masks)}
    out.update(
        {
            "silhouette_iou_min": float(min(ious.values())),
            "silhouette_iou_mean": float(np.mean(list(ious.values()))),
            "silhouette_iou": ious,
        }
    )
    gt = None if ds is None else ds.root / "gt" / "mesh.ply"
    if gt is not None and gt.is_file():
        gv, gf, _, _ = io.read_mesh(gt, field="ground truth")
        out.update(evaluate.surface_metrics(V, F, gv, gf))
        for name, prefix in SURFACES:
            if (run / name).is_file():
                av, af, _, _ = io.read_mesh(run / name)
                out.update({f"{prefix}_{k}": v for k, v in evaluate.surface_metrics(av, af, gv, gf).items()})
    if (run / rf.SHAPE_INFO).is_file():
        out["method"] = io.read_json(run / rf.SHAPE_INFO).get("method", "")
    if ds is not None and (ds.root / "gt" / "joints.json").is_file() and (run / rf.FIT_INFO).is_file():
        out["fit_mpjpe_m"] = skeleton_metrics(ds, io.read_json(run / rf.FIT_INFO)["joints"]).get("mpjpe_m")
    out.update(body_metrics(run, ds))
    if C is not None and ds is not None and all(ds.background_path(c.id) for c in cams):
        out.update(image_metrics("input", V, F, C, cams, ds, masks))
    return out


def calibration_metrics(run: Path, ds: Dataset) -> dict:
    """The rough calibration's error against gt/cameras.json (a set calibrated from its turntable)."""
    truth = ds.root / "gt" / "cameras.json"
    if (ds.root / "cameras.json").is_file() or not truth.is_file():
        return {}
    used = rf.read_cameras(run)
    by_id = {c.id: c for c in io.read_cameras(truth)}
    pts = io.read_mesh(ds.root / "gt" / "mesh.ply")[0][::10] if (ds.root / "gt" / "mesh.ply").is_file() else None
    err = calibrate.calibration_error(used, [by_id[c.id] for c in used], pts)
    out = {
        "calibration_rotation_deg_max": err["rotation_deg_max"],
        "calibration_centre_m_max": err["centre_m_max"],
        "calibration_focal_rel_max": err["focal_rel_max"],
    }
    if "reprojection_px_rms_mean" in err:
        out["calibration_reprojection_px"] = err["reprojection_px_rms_mean"]
    return out


def heldout_metrics(run: Path, heldout) -> dict:
    """PSNR and silhouette IoU of the coloured avatar in views the reconstruction never saw."""
    held = Dataset(heldout)
    V, F, C, _ = io.read_mesh(run / rf.AVATAR)
    # Held-out views are judged with their true cameras (gt/ of a captured-style set).
    truth = held.root / "gt" / "cameras.json"
    held_cams = held.cameras() if (held.root / "cameras.json").is_file() else io.read_cameras(truth)
    m = image_metrics("heldout", V, F, C, held_cams, held)
    return {
        "heldout_psnr_db": m["heldout_psnr_db"],
        "heldout_psnr_subject_db": m["heldout_psnr_subject_db"],
        "heldout_silhouette_iou": m["heldout_silhouette_iou"],
        "heldout_views": len(held.view_ids),
    }


def failed_metrics(run: Path, ds: Dataset) -> dict:
    """metrics.json of a run a stage refused (keep_failed): the refusal, and the hull's scores."""
    failed = io.read_json(run / rf.FAILED)
    metrics = {"failed": failed.get("error"), "failed_stage": failed.get("stage")}
    try:
        occ, origin, vs = io.read_hull(run / rf.HULL)
        metrics.update(hull_metrics(ds, occ, origin, vs))
        metrics.update(hull_surface_metrics(run, ds))
    except InputError:
        pass
    metrics["timings_s"] = {}
    return metrics


def cmd_evaluate(args) -> None:
    """metrics.json of a run folder against the dataset's gt/ (timings only when there is none)."""
    run = Path(args.run)
    check_output(run, [args.dataset, args.heldout])
    if args.out:
        check_output(args.out, [args.dataset, args.heldout], kind="file")
    ds = Dataset(args.dataset)
    check_ground_truth(ds)
    if (run / rf.FAILED).is_file():
        metrics = failed_metrics(run, ds)
        io.write_json(args.out or run / rf.METRICS, metrics)
        info(f"metrics of a failed run ({metrics['failed_stage']}): {metrics['failed']}")
        return
    occ, origin, vs = io.read_hull(run / rf.HULL)
    hull_info = io.read_json(run / rf.TIMINGS) if (run / rf.TIMINGS).is_file() else {}
    timings, left_out = hull_info.get("timings_s", {}), hull_info.get("views_left_out", [])
    for name, stage in ((rf.SLICES, "slice_moments"), (rf.SKELETON, "fit_skeleton")):
        if (run / name).is_file():
            timings[stage] = io.read_json(run / name).get("elapsed_s")
    t = time.perf_counter()
    metrics = hull_metrics(ds, occ, origin, vs)
    metrics.update(hull_surface_metrics(run, ds))
    if (run / rf.SKELETON).is_file():
        metrics.update(pose_metrics(ds, io.read_json(run / rf.SKELETON)))
    metrics.update(reference_metrics(run, ds))
    metrics.update(avatar_metrics(run, ds))
    metrics.update(calibration_metrics(run, ds))
    if args.heldout and (run / rf.AVATAR).is_file():
        metrics.update(heldout_metrics(run, args.heldout))
    for name, stage in STAGE_TIMES:
        if (run / name).is_file():
            timings[stage] = io.read_json(run / name).get("elapsed_s")
    timings["evaluate"] = time.perf_counter() - t
    metrics["timings_s"] = timings
    metrics["views"] = len(rf.read_cameras(run)) + len(left_out)  # as asked: the run's folder name
    if left_out:
        metrics["views_left_out"] = left_out
    metrics["resolution"] = args.resolution if args.resolution else None
    io.write_json(args.out or run / rf.METRICS, metrics)
    info(summary(metrics))


def summary(m: dict) -> str:
    """One line of a run's headline metrics."""
    keys = [k for k in ("hull_iou", "hull_gt_covered", "mpjpe_m", "surface_mean_m", "silhouette_iou_mean") if k in m]
    return "metrics: " + ", ".join(f"{k}={m[k]:.4f}" for k in keys) if keys else "metrics: no ground truth"


RUN_METRICS = re.compile(r"(?P<dataset>[^/]+)/v(?P<views>\d+)_r(?P<resolution>\d+)/metrics\.json$")


def cmd_aggregate(args) -> None:
    """summary.csv / summary.md, paper_table.md and the plots of many runs' metrics.json."""
    out = Path(args.out)
    check_output(out)
    rows = []
    for p in args.metrics:  # no progress bar: a refused file is then the only line on stderr
        m = RUN_METRICS.search(Path(p).as_posix())
        require(m is not None, p, "(path)", "a run's metrics.json under DATASET/vVIEWS_rRESOLUTION/")
        data = io.read_json(p)
        require(isinstance(data, dict), p, "(top level)", "a JSON object (a run's metrics)")
        require(isinstance(data.get("timings_s", {}), dict), p, "timings_s", "an object of seconds per stage")
        rows.append(aggregate.row_of(m["dataset"], int(m["views"]), int(m["resolution"]), data))
    rows.sort(key=lambda r: (r["dataset"], r["views"], r["resolution"]))
    aggregate.write_table(rows, out / "summary.csv", out / "summary.md")
    aggregate.paper_table(rows, out / "paper_table.md")
    aggregate.plots(rows, out / "plots")
    info(f"aggregated {len(rows)} runs into {out}")


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="metrics.json of a run folder against gt/")
    p.add_argument("dataset")
    p.add_argument("run")
    p.add_argument("--out", default=None)
    p.add_argument("--resolution", type=setting("resolution"), default=None)
    p.add_argument("--heldout", default=None, help="a dataset of views the reconstruction never saw")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("aggregate", help="one table and the plots of many runs' metrics.json")
    p.add_argument("out", help="folder for summary.csv, summary.md, paper_table.md and plots/")
    p.add_argument("metrics", nargs="+")
    p.set_defaults(func=cmd_aggregate)

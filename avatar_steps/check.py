"""The input check: is a set of calibrated views good enough to be reconstructed?

The paper leaves this to the user ("the principal issue is to determine a robust criterion to
decide when an input set of images is good enough to be reconstructed, a step currently performed
with user guidance"). :func:`check_dataset` decides it from the data alone, with the package's own
stages (the plane-sweep hull, its marching-cubes surface, the one renderer, the pose stage):

- **views**: how many, and how they surround the subject (the azimuths of the camera centres
  about the hull's vertical axis; opposite views see nearly the same outline, so the spread is
  also measured modulo 180 degrees);
- **frame**: a silhouette touching the image border is a subject cut by the frame; the view, the
  border, the body height where the border runs (from the hull: "bottom: at the knees") and the
  share of the subject outside the frame are reported. For the rest of the check such a border is *unknown*, not
  background: the view's mask is padded there with foreground so that it carves nothing;
- **consistency**: the hull carved from all views is rendered back into every view. Where the
  data are consistent each silhouette is covered (up to thin slivers of the voxel sampling); a
  compact region of a mask that the hull does not cover is what another view carved away. The
  hull of the other views is then carved for every view in turn (leave-one-out): the view whose
  removal makes the others consistent is the culprit, and how it disagrees tells a bad mask from
  a bad camera: a mask that *lacks* a part (e.g. a missing arm) is itself covered while the others
  are not; a mask with an *extra* region is not covered while the others are; a bad camera
  leaves both its own mask and the others uncovered, and the others' hull, rendered through it,
  matches its mask after a shift and roll of the image, which gives the camera's error in degrees;
- **pose**: the pose stage (``pipeline.pose_stage``) on the hull; a refusal (a SkeletonError: arms
  joined to the torso, no neck, ...) makes the set doubtful, with the stage's reason; and from the
  fitted skeleton, the views in which each forearm stands clear of the torso (self-occlusion).

Every reason carries a code, the view where it concerns one, the measured value and the
threshold. The verdict is ``unusable`` when a reason is, else ``doubtful`` when a reason is, else
``good``; a ``note`` (a hand touching the frame) is reported and changes nothing. Each criterion
is one function below; their thresholds and measurements are in :mod:`avatar_steps.criteria`, set
on the shipped specs and on copies of them damaged on purpose (``workflow/scripts/calibrate_check.py``,
``avatar_steps.damage``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avatar_steps import convention, criteria, dataset, pieces, pipeline
from avatar_steps.criteria import (
    BORDER_MIN_PX,
    CAMERA_UNUSABLE_MISSING,
    CAMERA_UNUSABLE_PX,
    CHECK_RESOLUTION,
    CUT_FEET_SHARE,
    CUT_NOTE_SHARE,
    CUT_UNUSABLE_SHARE,
    EXPLAINED_MIN,
    EXPLAINED_RATIO,
    MAX_AZIMUTH_GAP_DEG,
    MAX_DIRECTION_GAP_DEG,
    MIN_ARM_CLEAR_SHARE,
    MIN_VIEWS,
    OWN_MISSING,
    UNUSABLE_MISSING,
    arm_clearance,
    body_level,
    border_pixels,
    view_spread,
)
from avatar_steps.reference import silhouette_iou
from avatar_steps.skeleton import SkeletonError
from avatar_steps.verdict import VERDICTS, CheckResult, Reason, reason

# Read as check.<name> by the steps, the tests and the calibration script.
__all__ = [
    "CAMERA_UNUSABLE_MISSING",
    "CAMERA_UNUSABLE_PX",
    "CHECK_RESOLUTION",
    "CUT_NOTE_SHARE",
    "EXPLAINED_MIN",
    "MAX_DIRECTION_GAP_DEG",
    "MIN_VIEWS",
    "OWN_MISSING",
    "UNUSABLE_MISSING",
    "VERDICTS",
    "CheckResult",
    "Reason",
    "check_dataset",
    "check_folder",
]


@dataclass
class _Frame:
    """Borders each view's silhouette touches (view id -> borders), and the views padded there
    with foreground (unknown: it carves nothing) for the hulls."""

    cut: dict
    cams: list
    masks: list
    offsets: list  # (top, left) pad of each view


def _frame(cameras, masks, views) -> _Frame:
    """The frame: the borders the silhouettes touch; padded as unknown for the hulls."""
    cut = {}
    pad_cams, pad_masks, offsets = [], [], []
    for c, m in zip(cameras, masks):
        bp = border_pixels(m)
        views[c.id]["border_px"] = bp
        touched = [b for b, k in bp.items() if k >= BORDER_MIN_PX]
        if touched:
            cut[c.id] = touched
            pc, pm, off = criteria.pad_view(c, m, touched, c.width // 2, c.height // 2)
        else:
            pc, pm, off = c, m, (0, 0)
        pad_cams.append(pc)
        pad_masks.append(pm)
        offsets.append(off)
    return _Frame(cut, pad_cams, pad_masks, offsets)


def _hull_of_all(cameras, own, frame: _Frame, resolution, margin_px, views, summary):
    """The hull of all views, rendered back into each: (hull or None, each mask's uncovered share)."""
    h_all, err = criteria.carve(frame.cams, frame.masks, resolution, margin_px)
    summary["hull_error"] = err
    sil_all = criteria.render(h_all, cameras)
    missing = []
    for c, s, m in zip(cameras, sil_all, own):
        miss = criteria.share(criteria.core(m & ~s), m)
        missing.append(miss)
        views[c.id].update({"hull_iou": silhouette_iou(s, m), "uncovered": miss})
    summary["uncovered_max"] = float(max(missing))
    if h_all is not None and h_all.occupancy.any():
        idx = np.argwhere(h_all.occupancy)
        ys = h_all.grid.origin[1] + (idx[:, 1] + 0.5) * h_all.grid.voxel_size
        summary["hull_top_m"] = float(ys.max() + 0.5 * h_all.grid.voxel_size)
        summary["hull_bottom_m"] = float(ys.min() - 0.5 * h_all.grid.voxel_size)
    return h_all, missing


def _cut_by_frame(cameras, frame: _Frame, h_all, views, summary) -> list:
    """Subjects cut by the frame: the share beyond each touched border and the body height there."""
    out = []
    top_m = summary.get("hull_top_m")
    for i, c in enumerate(cameras):
        if c.id not in frame.cut:
            continue
        ps = criteria.render(h_all, [frame.cams[i]])[0]
        t0, l0 = frame.offsets[i]
        strips = {"top": ps[:t0], "bottom": ps[t0 + c.height :], "left": ps[:, :l0], "right": ps[:, l0 + c.width :]}
        total = max(int(ps.sum()), 1)
        for b in frame.cut[c.id]:
            lost = float(strips[b].sum() / total)
            level = criteria.cut_level(h_all, c, b)
            frac = None if (level is None or not top_m) else level / top_m
            at = (
                ""
                if frac is None
                else (
                    f" at {body_level(frac)} ({level:.2f} m, {frac:.0%} of the height)"
                    if b in ("top", "bottom")
                    else f" at the height of {body_level(frac)}"
                )
            )
            if b == "bottom":
                sev = "unusable" if lost >= CUT_FEET_SHARE else "note"
                thr = CUT_FEET_SHARE
            else:
                sev = "unusable" if lost >= CUT_UNUSABLE_SHARE else "doubtful" if lost >= CUT_NOTE_SHARE else "note"
                thr = CUT_UNUSABLE_SHARE if sev == "unusable" else CUT_NOTE_SHARE
            out.append(
                reason(
                    "cut_by_frame",
                    sev,
                    f"the subject {'is cut by' if sev != 'note' else 'touches'} the {b} border{at}: "
                    f"{views[c.id]['border_px'][b]} px on the border, the hull puts {lost:.1%} of the subject outside the frame",
                    view=c.id,
                    value=lost,
                    threshold=thr,
                    border=b,
                    border_px=views[c.id]["border_px"][b],
                    level_m=level,
                    level_fraction=frac,
                    level_name=None if frac is None else body_level(frac),
                )
            )
    return out


def _leave_one_out(cameras, own, frame: _Frame, resolution, margin_px, views):
    """The hull of the other views for each view in turn: the others' worst uncovered share without
    it, its own silhouette through that hull, and the hull."""
    n = len(cameras)
    rest, loo_sil, loo_hulls = [], [], []
    for i, c in enumerate(cameras):
        others = [j for j in range(n) if j != i]
        h_i, _ = criteria.carve(
            [frame.cams[j] for j in others], [frame.masks[j] for j in others], resolution, margin_px
        )
        S = criteria.render(h_i, cameras)
        loo_sil.append(S[i])
        loo_hulls.append(h_i)
        miss_o = [criteria.share(criteria.core(own[j] & ~S[j]), own[j]) for j in others]
        rest.append(float(max(miss_o)))
        views[c.id].update(
            {
                "loo_iou": silhouette_iou(S[i], own[i]),
                "loo_uncovered": criteria.share(criteria.core(own[i] & ~S[i]), own[i]),
                "loo_excess": criteria.share(criteria.core(S[i] & ~own[i]), own[i]),
                "others_uncovered_without": rest[-1],
            }
        )
    return rest, loo_sil, loo_hulls


def _consistency(cameras, own, frame: _Frame, missing, h_all, resolution, margin_px, views, summary, details=True):
    """Consistency, leave one out: the view whose removal explains the uncovered pixels, and how it
    disagrees (a camera, a mask lacking a part, a mask with an extra region), or views that
    disagree with no one to blame. Returns (reasons, the hull without the culprit).

    Without ``details``, the hulls of the views left out (one carve and one render per view) are
    made only where the all-view hull leaves pixels uncovered: elsewhere no culprit can be found."""
    n = len(cameras)
    worst = float(max(missing))
    if not details and worst < EXPLAINED_MIN:
        summary.update({"culprit": None, "uncovered_without_culprit": None})
        return criteria.disagreement(cameras, missing, worst), h_all
    rest, loo_sil, loo_hulls = _leave_one_out(cameras, own, frame, resolution, margin_px, views)
    # The culprit: the view whose removal leaves the others most consistent; among near ties
    # (opposite views of a 4-view set explain each other), the one whose own mask is covered.
    order = sorted(range(n), key=lambda i: (round(rest[i], 3), missing[i]))
    k = order[0]
    alt = [cameras[i].id for i in order[1:] if rest[i] <= rest[k] + 0.005]
    explained = worst >= EXPLAINED_MIN and rest[k] <= EXPLAINED_RATIO * worst
    summary.update({"culprit": cameras[k].id if explained else None, "uncovered_without_culprit": rest[k]})
    if not explained:
        return criteria.disagreement(cameras, missing, worst), h_all
    vid = cameras[k].id
    others_max = max(missing[j] for j in range(n) if j != k)
    sev = "unusable" if worst >= UNUSABLE_MISSING else "doubtful"
    also = f" (or {', '.join(alt)}: they explain each other)" if alt else ""
    det = {
        "uncovered_without": rest[k],
        "own_uncovered": missing[k],
        "others_uncovered": others_max,
        "loo_iou": views[vid]["loo_iou"],
        "loo_excess": views[vid]["loo_excess"],
        "also_possible": alt,
    }
    if missing[k] >= OWN_MISSING and others_max >= OWN_MISSING:
        found = criteria.camera_misaligned(loo_sil[k], own[k], cameras[k], worst, also, det)
    elif missing[k] < OWN_MISSING:
        hit = cameras[int(np.argmax(missing))].id
        found = reason(
            "mask_lacks_part",
            sev,
            f"the mask lacks what the other views show: it carves {worst:.1%} of {hit}'s silhouette away "
            f"({rest[k]:.1%} without it){also}",
            view=vid,
            value=worst,
            threshold=UNUSABLE_MISSING if sev == "unusable" else EXPLAINED_MIN,
            **det,
        )
    else:
        # The hull is an intersection: what the other views rule out never reaches it.
        found = reason(
            "mask_extra_region",
            "doubtful",
            f"the mask holds a region ({missing[k]:.1%} of it) that the other views rule out (the hull drops "
            f"it; the colour stage may not){also}",
            view=vid,
            value=missing[k],
            threshold=EXPLAINED_MIN,
            **det,
        )
    return [found], loo_hulls[k]


def _views_and_spread(cameras, h_free, views, summary) -> list:
    """Views and their spread: how many, and the gaps between their azimuths about the subject's
    axis (the centre of the consistent hull, else the point the optical axes meet)."""
    n = len(cameras)
    out = []
    centre = criteria.hull_centre(h_free)
    if centre is None:
        centre = criteria.axis_centre(cameras)
    spread = view_spread(cameras, centre)
    for c, a in zip(cameras, spread["azimuths_deg"]):
        views[c.id]["azimuth_deg"] = a
    summary.update({k: v for k, v in spread.items() if k != "azimuths_deg"})
    if n < MIN_VIEWS:
        out.append(
            reason(
                "too_few_views",
                "unusable",
                f"{n} view{'s' if n != 1 else ''}: a hull needs at least "
                f"{MIN_VIEWS} (two views carve a prism, not a body)",
                value=n,
                threshold=MIN_VIEWS,
            )
        )
    else:
        if spread["max_gap_deg"] > MAX_AZIMUTH_GAP_DEG:
            out.append(
                reason(
                    "views_one_sided",
                    "doubtful",
                    f"the views leave a gap of {spread['max_gap_deg']:.0f} "
                    "degrees around the subject: one side is never seen",
                    value=spread["max_gap_deg"],
                    threshold=MAX_AZIMUTH_GAP_DEG,
                )
            )
        if spread["max_direction_gap_deg"] > MAX_DIRECTION_GAP_DEG:
            out.append(
                reason(
                    "few_directions",
                    "doubtful",
                    f"the view directions (modulo 180 degrees: opposite views see the same "
                    f"outline) leave a gap of {spread['max_direction_gap_deg']:.0f} degrees: limbs may join the torso "
                    "in the hull",
                    value=spread["max_direction_gap_deg"],
                    threshold=MAX_DIRECTION_GAP_DEG,
                )
            )
    return out


def _pose(h_all, cameras, views, summary) -> list:
    """Pose and self-occlusion: the pose stage on the all-view hull (a refusal is doubtful), and
    the share of views in which each forearm stands clear of the torso."""
    out = []
    sk = pipeline.pose_stage(h_all.occupancy, h_all.grid).skeleton
    if isinstance(sk, SkeletonError):
        summary["pose"] = f"{sk.part}: {sk.expected}"
        out.append(
            reason(
                "pose_refused",
                "doubtful",
                f"the pose stage cannot read the hull as one standing person: "
                f"{sk.part}: {sk.expected} (self-occlusion, or limbs that no view separates)"
                + (
                    ""
                    if sk.part in pipeline.NOT_SEARCHED
                    else "; the pose search (the body model fitted to the silhouettes) will be tried"
                ),
                value=None,
                part=sk.part,
                expected=sk.expected,
            )
        )
        return out
    summary["pose"] = "ok"
    clear = arm_clearance(sk.joints, sk.forward, cameras)
    for vid, row in clear.items():
        views[vid]["forearm_clear"] = row
    for side, name in (("l", "left"), ("r", "right")):
        vals = [row[side] for row in clear.values() if side in row]
        if not vals:
            continue
        share = float(np.mean(vals))
        summary[f"{name}_forearm_clear_share"] = share
        if share < MIN_ARM_CLEAR_SHARE:
            out.append(
                reason(
                    "arm_hidden",
                    "doubtful",
                    f"the {name} forearm is clear of the torso in {sum(vals)} of "
                    f"{len(vals)} views: it merges with the torso in most views (self-occlusion)",
                    value=share,
                    threshold=MIN_ARM_CLEAR_SHARE,
                    side=name,
                )
            )
    return out


# ---------------------------------------------------------------- the check
def check_dataset(
    cameras, masks, resolution: int = CHECK_RESOLUTION, margin_px: int = 0, pose: bool = True, details: bool = True
) -> CheckResult:
    """Judge a set of views: ``cameras`` (list of :class:`Camera`) and their silhouettes ``masks``
    ((H, W) bool each, as the pipeline would carve them). ``margin_px`` grows the silhouettes
    before carving, as the pipeline does for a rough calibration. Pure: reads and writes no file.
    Without ``details`` the reasons and the verdict are the same, but the per-view leave-one-out
    figures are left out where no view's pixels go uncovered (the check after a reconstruction).
    """
    cameras, masks = list(cameras), [np.asarray(m, bool) for m in masks]
    n = len(cameras)
    if n == 0 or len(masks) != n:
        raise ValueError("need one mask per camera and at least one view")
    views = {c.id: {"mask_px": int(m.sum())} for c, m in zip(cameras, masks)}
    summary: dict = {"views": n, "resolution": resolution, "margin_px": margin_px}
    frame = _frame(cameras, masks, views)
    own = masks  # compared with the masks as given (a margin grows only what is carved)
    h_all, missing = _hull_of_all(cameras, own, frame, resolution, margin_px, views, summary)
    reasons = _cut_by_frame(cameras, frame, h_all, views, summary)
    h_free = h_all
    if n >= MIN_VIEWS:
        found, h_free = _consistency(
            cameras, own, frame, missing, h_all, resolution, margin_px, views, summary, details
        )
        reasons += found
    summary["hull_iou_min"] = float(min(v["hull_iou"] for v in views.values()))
    # The subject's axis: the consistent hull's (without the culprit, if one was found).
    view_reasons = _views_and_spread(cameras, h_free, views, summary)
    # Pose and self-occlusion, on the all-view hull, when the data carve a consistent one.
    blocking = any(r.severity == "unusable" and r.code != "cut_by_frame" for r in reasons)
    if pose and n >= MIN_VIEWS and h_all is not None and h_all.occupancy.any() and not blocking:
        h_pose = h_all
        if not pieces.is_one_body(h_all.occupancy, h_all.grid.voxel_size):  # as the hull stage does
            h_pose, kept = pieces.one_body_views(
                lambda c, m, _: criteria.carve(c, m, resolution, margin_px)[0] or h_all,
                frame.cams,
                frame.masks,
                None,
                pipeline.MIN_POSE_VIEWS,
            )
            for i in sorted(set(range(n)) - set(kept)):
                reasons.append(reason("view_cuts_body", "doubtful", criteria.CUTS_BODY, view=cameras[i].id))
        reasons += _pose(h_pose, cameras, views, summary)
    elif pose:
        summary["pose"] = "not run (too few views, or no consistent hull)"
    reasons[:0] = view_reasons
    sev = {r.severity for r in reasons}  # "note": reported, the verdict unchanged
    verdict = "unusable" if "unusable" in sev else "doubtful" if "doubtful" in sev else "good"
    return CheckResult(verdict, reasons, views, summary)


def check_folder(
    path,
    views: int | None = None,
    resolution: int = CHECK_RESOLUTION,
    margin_px: int = 0,
    threshold: float | None = None,
) -> CheckResult:
    """Check a dataset folder as the pipeline would read it: masks given or segmented against the
    plates (``dataset.segment_views``), cameras given or roughly calibrated
    (``dataset.dataset_cameras``), ``views`` of them taken evenly. Bad input raises
    :class:`InputError` as every stage does."""
    ds = dataset.Dataset(path)
    params = dataset.segment_params(threshold)
    all_masks = dataset.segment_views(ds, dataset.view_stubs(ds), params)
    cams_all, cal = dataset.dataset_cameras(ds, all_masks)
    idx = dataset.select_views(len(cams_all), views)
    res = check_dataset([cams_all[i] for i in idx], [all_masks[i] for i in idx], resolution, margin_px)
    res.summary["dataset"] = ds.name
    # The cameras' convention, on all views (half a pixel: a note, and only for given cameras).
    found = convention.self_check(cams_all, all_masks, pixel=cal["source"] == "cameras.json")
    if found is not None and found.code != "poor":
        severity = "note" if found.code.startswith("pixel") else "unusable"
        line = found.message("check").split(": ", 1)[1]
        res.reasons.insert(0, reason("convention", severity, line, value=found.iou))
        res.verdict = "unusable" if severity == "unusable" else res.verdict
    return res

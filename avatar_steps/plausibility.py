"""Plausibility of a reconstruction before it is reported as a success.

Two kinds of evidence, both from the images, neither from a ground truth:

- **Before the work**: the subject must be tall enough in the images for the slices to separate
  its limbs (:func:`avatar_steps.silhouette.require_subject_size`, called by the hull stage).
- **After the work**: the input check's criteria (:mod:`avatar_steps.check`) that predict a
  failed reconstruction (a bad camera, a mask that disagrees with the others, a subject cut by
  the frame) are run on the same views; and the avatar is projected into every view and
  compared with the subject's silhouette. What they find becomes warnings in ``metrics.json``
  and on stderr; ``reconstruct --strict`` refuses the run instead.
"""

from __future__ import annotations

from avatar_steps import check, reference

# A view whose avatar silhouette overlaps the subject's by less than this (IoU) is flagged: the
# fitted and paper avatars of every synthetic and captured set are above 0.9 in every view.
MIN_VIEW_IOU = 0.8
# An avatar whose silhouettes overlap the subject's by less than this on average is doubtful: set
# on the population's calibration half (128^3), where it flags 7 of the 8 fits over 4 cm MPJPE at
# 8 views and 3 of the 42 others, 15 of 16 and 9 of 34 at 4 views (docs/reliability.md).
MIN_MEAN_IOU = 0.95


def check_warnings(cams, masks, margin_px: int = 0) -> list:
    """The input check's doubtful and unusable reasons on these views, as warning dicts."""
    res = check.check_dataset(cams, masks, check.CHECK_RESOLUTION, margin_px, pose=False, details=False)
    return [
        {"code": r.code, "severity": r.severity, "view": r.view, "message": r.message}
        for r in res.reasons
        if r.severity in ("doubtful", "unusable")
    ]


def avatar_warnings(vertices, faces, cams, masks) -> list:
    """Views where the avatar's silhouette disagrees with the subject's (IoU below MIN_VIEW_IOU),
    unusable; and the avatar as a whole where its mean IoU is below MIN_MEAN_IOU, doubtful."""
    out, ious = [], []
    for c, a, m in zip(cams, reference.silhouettes(vertices, faces, cams), masks):
        iou = reference.silhouette_iou(a, m)
        ious.append(iou)
        if iou < MIN_VIEW_IOU:
            out.append(
                {
                    "code": "avatar_disagrees",
                    "severity": "unusable",
                    "view": c.id,
                    "message": f"the avatar's silhouette overlaps the subject's by IoU {iou:.2f} "
                    f"(at least {MIN_VIEW_IOU} expected)",
                }
            )
    mean = sum(ious) / len(ious) if ious else 1.0
    if mean < MIN_MEAN_IOU:
        out.append(
            {
                "code": "avatar_disagrees_overall",
                "severity": "doubtful",
                "view": None,
                "message": f"the avatar's silhouettes overlap the subject's by IoU {mean:.3f} on average "
                f"(at least {MIN_MEAN_IOU} expected): its pose may be wrong, as under a thick garment",
            }
        )
    return out

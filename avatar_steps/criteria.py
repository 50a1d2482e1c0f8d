"""The input check's criteria: their thresholds and the measurements they are applied to.

:mod:`avatar_steps.check` judges a set of views criterion by criterion; this module holds where
each line is drawn (the thresholds, with the numbers they separate) and what is measured: the
views' azimuths and their gaps, the pixels on the image borders and the views padded past them,
the hulls carved and rendered back into the views, the camera offset that re-registers a view,
the height at which a border runs through the hull, and the forearms' clearance of the torso.

The thresholds were set on the shipped specs and on copies of them damaged on purpose
(``workflow/scripts/calibrate_check.py``, ``avatar_steps.damage``); each comment gives the
numbers they separate (wolf and the pose specs at 8 views of 256x512, hull 128^3).
"""

from __future__ import annotations

import numpy as np

from avatar_steps import hull
from avatar_steps.cameras import Camera
from avatar_steps.reference import silhouette_iou, silhouettes
from avatar_steps.verdict import Reason, reason

# ---------------------------------------------------------------- thresholds
#: Resolution of the check's hulls: 128^3 (1.2-1.5 cm voxels on a standing person). The undamaged
#: specs' silhouettes are then covered by the reprojected hull to the opening below (uncovered share
#: 0.000 on all 9 pose and wolf specs); 192^3 gave the same shares at twice the time.
CHECK_RESOLUTION = 128
#: Views needed at all: two views carve a diamond-shaped prism, not a body (the sweep's 2-view
#: runs are all refused by the pose stage; wolf's 3 views are refused too, but the check says so
#: through the pose stage's own refusal, doubtful).
MIN_VIEWS = 3
#: Largest gap between the views' azimuths around the subject: beyond it one side of the subject
#: is never seen (3 views at 120 degrees pass).
MAX_AZIMUTH_GAP_DEG = 150.0
#: Largest gap between the view directions modulo 180 degrees (opposite views see mirrored
#: outlines): 8 views at 45 degrees give 45; 4 views at 90 degrees give 90, and with 4 views the
#: hull joins an arm to the torso for half of the population's subjects (README), so they are
#: doubtful.
MAX_DIRECTION_GAP_DEG = 60.0
#: Mask pixels on an image border row / column for the subject to count as cut there (one
#: pixel can be a stray segmentation speck).
BORDER_MIN_PX = 2
#: A cut is measured by the share of the subject's projected area beyond the border (the hull of
#: the other views, which the cut view leaves unknown there, rendered through that view with its
#: image grown past the border). Below CUT_NOTE_SHARE a side or top border only touches the
#: subject: noted, the verdict unchanged (the shipped legs_apart and turned_torso specs have a hand
#: at the side border of some views, 0.8 % and 0.1 % outside, and reconstruct to 1.1 and 1.0 mm
#: (fit); lean 0.2 %, 1.1 mm; roberto's and miki's fingertips touch it, 0.0 %).
CUT_NOTE_SHARE = 0.02
#: Beyond the bottom border the feet are lost first, and the pose stage reads the facing from
#: them: any loss over this share is unusable. One view of wolf cut at the ankles (4.9 % outside):
#: surface 5.2 mm (fit; 10.5 mm paper) but MPJPE 38.6 cm, left and right swapped; at the shins
#: (10.8 %): 6.1 mm, 40.9 cm; at the knees (19.5 %): refused. A sole on the bottom row is noted.
CUT_FEET_SHARE = 0.005
#: Beyond the top or a side border: from this share the set is unusable; between CUT_NOTE_SHARE
#: and it, doubtful. A cut through the middle of the head in one view (2.3 % outside) reconstructs
#: to 1.3 mm and 2.8 cm (doubtful); larger top or side cuts were not in the calibration (a guess:
#: twice the head's cut).
CUT_UNUSABLE_SHARE = 0.04
#: Side length (pixels) of the opening that keeps only compact uncovered regions: slivers along
#: the outline (voxel sampling, the renderer's rasterisation) are under 3 px wide; an arm in a
#: 256x512 view is 12-18 px wide, a hand 7-10 px.
CORE_OPEN_PX = 7
#: Share of a mask left uncovered by the all-view hull (after the opening) that one view must
#: explain to be named: removing it brings the others under EXPLAINED_RATIO of it. Undamaged specs:
#: 0.000; miki 0.015, roberto 0.036 (rough turntable calibration: fingertips, doubtful); wolf's
#: left hand painted out of one view 0.028 (1.6 mm fit, 5.8 mm paper: doubtful); a camera panned
#: by 0.5 degree 0.005 (5.7 mm: passes).
EXPLAINED_MIN = 0.01
#: The culprit's removal must bring the others' uncovered share under this fraction of the
#: all-view value (missing arm: 0.092 -> 0.000; camera panned 5 degrees: 0.98 -> 0.000).
EXPLAINED_RATIO = 0.35
#: Uncovered share that no single view explains, from which the views disagree (doubtful), e.g.
#: calibration errors spread over several views; the undamaged specs leave 0.000.
DISAGREE_DOUBTFUL = 0.03
#: Uncovered share from which a mask lacking a part, or views that disagree, make the set
#: unusable: an arm painted out of one view carves 0.092 (wolf), 0.101 (step), 0.077 (roberto)
#: of another view's silhouette away, and each run is refused by the pose stage; a hand, 0.028,
#: reconstructs to 1.6 mm.
UNUSABLE_MISSING = 0.06
#: A culprit camera is unusable when re-registering it needs an image shift (pan or tilt) of this
#: many pixels or more, or when this share of a silhouette is carved away. On wolf (f = 620 px) a
#: pan or tilt of 1 degree is 11 px: tilt 1 carves the feet (refused), pan 1 reconstructs to
#: 11.5 mm (the one survivor, a false alarm); 1.5, 2 and 5 degrees are all refused (also on
#: arms_raised); a roll moves the outline less (roll 3 and 5 degrees: 3.5 and 5.7 mm, doubtful);
#: 0.5 degree (5 px) leaves 0.5 % uncovered, under EXPLAINED_MIN (5.7 mm, passes).
CAMERA_UNUSABLE_PX = 8.0
CAMERA_UNUSABLE_MISSING = 0.3
#: Own-view share (own mask uncovered by the all-view hull) above which the culprit's own mask is
#: inconsistent too (a bad camera, or a mask with an extra region) rather than only the others.
OWN_MISSING = 0.01
#: Largest image shift (pixels) and roll (degrees) searched to re-register a culprit camera.
MAX_SHIFT_PX = 80
MAX_ROLL_DEG = 8.0
#: Views (share) in which each forearm must stand clear of the projected torso; below, the arms
#: merge with the torso in most views (self-occlusion). Wolf: each arm clear in 6 of 8 views,
#: arms_forward and sit_on_air 4 of 8; wolf with its arms hanging against the torso: 0 of 8
#: (reconstructs to 2.6 mm with 8 views, but MPJPE 10.4 cm with 4: doubtful).
MIN_ARM_CLEAR_SHARE = 0.25


# ---------------------------------------------------------------- measurements
def core(region: np.ndarray, k: int = CORE_OPEN_PX) -> np.ndarray:
    """The compact part of ``region``: what an opening by a k-pixel disc keeps."""
    import cv2

    ker = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    return cv2.morphologyEx(region.astype(np.uint8), cv2.MORPH_OPEN, ker) > 0


def share(region: np.ndarray, mask: np.ndarray) -> float:
    """``region``'s pixel count as a share of ``mask``'s."""
    return float(region.sum() / max(int(mask.sum()), 1))


def hull_centre(h):
    if h is None or not h.occupancy.any():
        return None
    return h.grid.origin + (np.argwhere(h.occupancy).mean(0) + 0.5) * h.grid.voxel_size


def axis_centre(cameras) -> np.ndarray:
    """The point nearest to every optical axis (least squares): where the views look."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for c in cameras:
        d = c.R[2]
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ c.center
    return np.linalg.lstsq(A, b, rcond=None)[0]


def view_spread(cameras, centre) -> dict:
    """Azimuths (degrees, about the vertical through ``centre``) of the camera centres; the
    largest gap between them, and between the view directions modulo 180 degrees."""
    az = np.array([np.degrees(np.arctan2(c.center[0] - centre[0], c.center[2] - centre[2])) % 360 for c in cameras])

    def gap(a, period):
        a = np.sort(a % period)
        if len(a) < 2:
            return float(period)
        return float(max(np.max(np.diff(a)), period - (a[-1] - a[0])))

    return {"azimuths_deg": az.tolist(), "max_gap_deg": gap(az, 360.0), "max_direction_gap_deg": gap(az, 180.0)}


def border_pixels(mask: np.ndarray) -> dict:
    return {
        "top": int(mask[0].sum()),
        "bottom": int(mask[-1].sum()),
        "left": int(mask[:, 0].sum()),
        "right": int(mask[:, -1].sum()),
    }


def pad_view(cam: Camera, mask: np.ndarray, borders, pad_x: int, pad_y: int):
    """The view with its image grown past the cut ``borders``; the new pixels are foreground
    (unknown: they carve nothing). K's principal point follows a top or left pad."""
    top = pad_y if "top" in borders else 0
    bottom = pad_y if "bottom" in borders else 0
    left = pad_x if "left" in borders else 0
    right = pad_x if "right" in borders else 0
    m = np.pad(mask, ((top, bottom), (left, right)), constant_values=True)
    K = cam.K.copy()
    K[0, 2] += left
    K[1, 2] += top
    return (
        Camera(cam.id, cam.width + left + right, cam.height + top + bottom, K, cam.R, cam.t, cam.dist),
        m,
        (top, left),
    )


def carve(cameras, masks, resolution, margin_px):
    """The hull of the views (None and the error's text when they carve none)."""
    try:
        return hull.visual_hull(cameras, masks, resolution, margin_px=margin_px), None
    except ValueError as e:
        return None, str(e)


def render(h, cameras) -> list:
    """The hull's marching-cubes surface rendered into ``cameras`` (empty masks for no hull)."""
    if h is None or not h.occupancy.any():
        return [np.zeros((c.height, c.width), bool) for c in cameras]
    V, F = hull.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    return silhouettes(V, F, cameras)


def camera_offset(sil: np.ndarray, mask: np.ndarray, cam: Camera) -> dict:
    """Re-register a view: the image shift (and roll about the principal point) that best lays
    ``mask`` onto ``sil`` (the other views' hull rendered through this camera), as IoU before and
    after and the rotation (pan, tilt, roll, degrees) of the camera that it amounts to."""
    import cv2
    from scipy.signal import fftconvolve

    S = sil.astype(np.float32)
    best = (silhouette_iou(sil, mask), 0.0, 0.0, 0.0)
    before = best[0]
    cx, cy = float(cam.K[0, 2]), float(cam.K[1, 2])
    ns, h, w = S.sum(), S.shape[0], S.shape[1]
    for roll in np.arange(-MAX_ROLL_DEG, MAX_ROLL_DEG + 1e-9, 1.0):
        M = mask.astype(np.float32)
        if roll:
            A = cv2.getRotationMatrix2D((cx, cy), float(roll), 1.0)
            M = cv2.warpAffine(M, A, (w, h), flags=cv2.INTER_NEAREST)
        # Intersection of S and M shifted by (dy, dx), for every shift at once.
        inter = fftconvolve(S, M[::-1, ::-1], mode="full")
        union = ns + M.sum() - inter
        iou = np.where(union > 0, inter / np.maximum(union, 1), 0)
        oy, ox = h - 1, w - 1  # zero shift in the 'full' output
        win = iou[max(oy - MAX_SHIFT_PX, 0) : oy + MAX_SHIFT_PX + 1, max(ox - MAX_SHIFT_PX, 0) : ox + MAX_SHIFT_PX + 1]
        j, i = np.unravel_index(int(np.argmax(win)), win.shape)
        if win[j, i] > best[0] + 1e-6:
            best = (
                float(win[j, i]),
                float(i + max(ox - MAX_SHIFT_PX, 0) - ox),
                float(j + max(oy - MAX_SHIFT_PX, 0) - oy),
                float(roll),
            )
    iou, dx, dy, roll = best
    pan = float(np.degrees(np.arctan2(dx, cam.K[0, 0])))
    tilt = float(np.degrees(np.arctan2(dy, cam.K[1, 1])))
    return {
        "iou_before": before,
        "iou_after": iou,
        "shift_px": [dx, dy],
        "roll_deg": roll,
        "pan_deg": pan,
        "tilt_deg": tilt,
        "rotation_deg": float(np.sqrt(pan**2 + tilt**2 + roll**2)),
    }


LEVELS = (
    (0.06, "the feet"),
    (0.2, "the shins"),
    (0.33, "the knees"),
    (0.47, "the thighs"),
    (0.56, "the hips"),
    (0.7, "the waist"),
    (0.8, "the chest"),
    (0.86, "the shoulders"),
    (0.89, "the neck"),
    (1.01, "the head"),
)


def body_level(fraction: float) -> str:
    """A body part at a height given as a fraction of the standing subject's height."""
    for top, name in LEVELS:
        if fraction < top:
            return name
    return "above the head"


def cut_level(h, cam: Camera, border: str) -> float | None:
    """World height (metres) where ``border`` of the view runs through the hull: the median height
    of the hull's voxels that project onto that border's pixel row or column."""
    if h is None or not h.occupancy.any():
        return None
    idx = np.argwhere(h.occupancy)
    X = h.grid.origin + (idx + 0.5) * h.grid.voxel_size
    uv, z = cam.project(X)
    u, v = uv[:, 0], uv[:, 1]
    inside = (z > 0) & (u > -0.5) & (u < cam.width - 0.5) & (v > -0.5) & (v < cam.height - 0.5)
    band = {"top": v < 1.5, "bottom": v > cam.height - 2.5, "left": u < 1.5, "right": u > cam.width - 2.5}[border]
    sel = inside & band
    if not sel.any():
        return None
    return float(np.median(X[sel, 1]))


# ---------------------------------------------------------------- self-occlusion
def _torso_polygon(joints: dict, forward: np.ndarray, cam: Camera) -> np.ndarray | None:
    """The torso as a box (hips to the base of the neck, shoulders' width, 0.6 of it deep)
    projected into the view: its 2D convex hull."""
    import cv2

    need = ("l_shoulder", "r_shoulder", "l_hip", "r_hip", "vc7")
    if not all(k in joints for k in need):
        return None
    J = {k: np.asarray(v, float) for k, v in joints.items()}
    lr = J["l_shoulder"] - J["r_shoulder"]
    lr[1] = 0
    half_w = 0.5 * float(np.linalg.norm(lr))
    lr = lr / max(np.linalg.norm(lr), 1e-9)
    f = np.asarray(forward, float)
    f = f - lr * float(f @ lr)
    f[1] = 0
    f = f / max(np.linalg.norm(f), 1e-9)
    half_d = 0.6 * half_w
    lo = 0.5 * (J["l_hip"] + J["r_hip"])
    hi = J["vc7"]
    corners = [p + a * half_w * lr + b * half_d * f for p in (lo, hi) for a in (-1, 1) for b in (-1, 1)]
    uv, z = cam.project(np.array(corners))
    if np.any(z <= 0):
        return None
    return cv2.convexHull(uv.astype(np.float32))


def arm_clearance(joints: dict, forward, cameras) -> dict:
    """Per view, which forearms (elbow to wrist, 5 points) project clear of the torso box:
    {view id: {"l": bool, "r": bool}}."""
    import cv2

    out = {}
    for cam in cameras:
        poly = _torso_polygon(joints, forward, cam)
        row = {}
        for side in ("l", "r"):
            e, w = f"{side}_elbow", f"{side}_wrist"
            if poly is None or e not in joints or w not in joints:
                continue
            P = np.linspace(np.asarray(joints[e], float), np.asarray(joints[w], float), 5)
            uv, _ = cam.project(P)
            row[side] = bool(all(cv2.pointPolygonTest(poly, (float(a), float(b)), False) < 0 for a, b in uv))
        out[cam.id] = row
    return out


def camera_misaligned(sil, mask, cam, worst, also, det) -> Reason:
    """Camera offset: the culprit's mask and the others' hull both uncovered; re-registering the view
    (``sil``, the others' hull through it, against its ``mask``) gives the camera's error."""
    off = camera_offset(sil, mask, cam)
    shift = float(np.hypot(*off["shift_px"]))
    bad_cam = shift >= CAMERA_UNUSABLE_PX or worst >= CAMERA_UNUSABLE_MISSING
    det.update({"offset": off, "shift_px": shift})
    if off["iou_after"] >= 0.5:
        how = (
            f"their hull matches this mask only after turning the camera by about "
            f"{off['rotation_deg']:.1f} degrees (pan {off['pan_deg']:.1f}, tilt {off['tilt_deg']:.1f}, "
            f"roll {off['roll_deg']:.0f}; IoU {off['iou_before']:.2f} -> {off['iou_after']:.2f})"
        )
    else:
        bad_cam = True
        how = (
            f"no shift or roll of up to {MAX_SHIFT_PX} px / {MAX_ROLL_DEG:.0f} degrees lays this mask on "
            f"their hull (IoU {off['iou_after']:.2f}): the camera is far off, or looks elsewhere"
        )
    return reason(
        "camera_misaligned",
        "unusable" if bad_cam else "doubtful",
        f"the camera disagrees with the other views: {how}; {worst:.1%} of a silhouette is carved away{also}",
        view=cam.id,
        value=shift,
        threshold=CAMERA_UNUSABLE_PX,
        rotation_deg=off["rotation_deg"],
        uncovered=worst,
        **det,
    )


def disagreement(cameras, missing, worst) -> list:
    """Uncovered pixels that no single view explains: the views disagree."""
    if worst < DISAGREE_DOUBTFUL:
        return []
    n = len(cameras)
    bad = [cameras[i].id for i in range(n) if missing[i] >= DISAGREE_DOUBTFUL]
    sev = "unusable" if worst >= UNUSABLE_MISSING else "doubtful"
    return [
        reason(
            "views_disagree",
            sev,
            f"no single hull explains the silhouettes: up to {worst:.1%} of a mask ({', '.join(bad)}) is carved "
            "away by other views, and no one view is to blame (calibration or segmentation errors in several)",
            view=cameras[int(np.argmax(missing))].id,
            value=worst,
            threshold=UNUSABLE_MISSING if sev == "unusable" else DISAGREE_DOUBTFUL,
            views_affected=bad,
        )
    ]


#: A view whose silhouette cuts the body (``pieces.one_body_views``): doubtful, the reconstruction leaves it out.
CUTS_BODY = (
    "with this view the hull is several bodies side by side, without it one person: its silhouette cuts "
    "the body (a garment the colour of the background?); the reconstruction leaves it out"
)

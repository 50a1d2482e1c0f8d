"""Rough calibration of a turntable capture, as the paper's real datasets were calibrated.

The subject stands on a turntable in front of one camcorder; what is known is the
camera's distance to the turntable's axis, its height, the subject's height and the
angle of each shot. The cameras are placed on that circle looking at the axis; the focal length,
when not given (``focal_px`` or ``fov_deg``, the vertical field of view), is
estimated from the subject's height in pixels as the paper does (a subject H
metres tall whose top and bottom project, at unit focal length, to normalised
rows v_top and v_bottom spans f (v_bottom - v_top) pixels), and the height the
camera aims at is found with it: feet on the floor and head at H must land on
the silhouette's bottom and top rows in every view (least squares). ``angles_deg`` is the camera's angle around the subject
(0 = in front, counter-clockwise seen from above), i.e. minus the turntable's turn.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.cameras import Camera, turntable_cameras


def focal_from_height(masks, angles, distance_m, camera_height_m, subject_height_m, width, height) -> float:
    """The focal length (pixels) that makes the subject as tall in the images as it is."""
    est = []
    for m, a in zip(masks, angles):
        rows = np.nonzero(m.any(axis=1))[0]
        if len(rows) == 0:
            continue
        h_px = rows[-1] - rows[0] + 1
        c = turntable_cameras(
            [a], distance_m, camera_height_m, subject_height_m / 2, width, height, 1.0, principal_point=(0.0, 0.0)
        )[0]
        uv, _ = c.project(np.array([[0.0, subject_height_m, 0.0], [0.0, 0.0, 0.0]]))
        span = uv[1, 1] - uv[0, 1]
        if span > 0:
            est.append(h_px / span)
    if not est:
        raise ValueError("no silhouette to measure the subject's height in pixels")
    return float(np.median(est))


def aim_and_focal(masks, angles, d, hc, H, width, height, focal=None) -> tuple[float, float]:
    """The camera's aim (the height it looks at on the axis) and, unless given, its focal length,
    so that the subject's feet (floor) and head (height H) land on its silhouette's bottom and
    top rows in every view (least squares; the paper's measure of the subject in pixels, with
    the tilt a hand-held set-up leaves)."""
    from scipy.optimize import least_squares

    rows = []
    for m, a in zip(masks, angles):
        r = np.nonzero(m.any(axis=1))[0]
        if len(r):
            rows.append((a, r[0] - 0.5, r[-1] + 0.5))
    if not rows:
        raise ValueError("no silhouette to measure the subject's height in pixels")
    f0 = focal or focal_from_height(masks, angles, d, hc, H, width, height)

    def residual(x):
        aim, f = x[0], (focal or x[1])
        out = []
        for a, top, bottom in rows:
            c = turntable_cameras([a], d, hc, aim, width, height, f)[0]
            uv, _ = c.project(np.array([[0.0, H, 0.0], [0.0, 0.0, 0.0]]))
            out += [uv[0, 1] - top, uv[1, 1] - bottom]
        return np.array(out)

    x0 = [H / 2] if focal else [H / 2, f0]
    sol = least_squares(residual, x0, x_scale=[0.1] if focal else [0.1, 50.0])
    return float(sol.x[0]), float(focal or sol.x[1])


def rough_cameras(turntable: dict, ids, masks, width: int, height: int) -> tuple[list, dict]:
    """Cameras from a turntable block (docs/conventions.md) and the silhouettes; and how f was found."""
    d = float(turntable["distance_m"])
    hc = float(turntable["camera_height_m"])
    H = float(turntable["subject_height_m"])
    angles = [float(a) for a in turntable["angles_deg"]]
    focal = None
    if "focal_px" in turntable:
        focal, how = float(turntable["focal_px"]), "given (focal_px)"
    elif "fov_deg" in turntable:
        focal, how = (height / 2) / np.tan(np.deg2rad(turntable["fov_deg"]) / 2), "from fov_deg (vertical)"
    else:
        how = "from the subject's height in pixels"
    aim, f = aim_and_focal(masks, angles, d, hc, H, width, height, focal)
    cams = turntable_cameras(angles, d, hc, aim, width, height, f, ids=list(ids))
    return cams, {"focal_px": f, "focal_source": how, "look_at_height_m": aim}


def calibration_error(cams: list[Camera], truth: list[Camera], points: np.ndarray | None = None) -> dict:
    """Rotation (degrees), centre (metres), focal (relative) and reprojection (pixels) errors."""
    from scipy.spatial.transform import Rotation

    rot, cen, foc, rep = [], [], [], []
    for c, t in zip(cams, truth):
        rot.append(float(np.degrees(Rotation.from_matrix(c.R @ t.R.T).magnitude())))
        cen.append(float(np.linalg.norm(c.center - t.center)))
        foc.append(float(abs(c.K[0, 0] - t.K[0, 0]) / t.K[0, 0]))
        if points is not None:
            a, _ = c.project(points)
            b, _ = t.project(points)
            rep.append(float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1)))))
    out = {
        "rotation_deg_max": max(rot),
        "centre_m_max": max(cen),
        "focal_rel_max": max(foc),
        "per_view": {
            c.id: {"rotation_deg": r, "centre_m": e, "focal_rel": f} for c, r, e, f in zip(cams, rot, cen, foc)
        },
    }
    if rep:
        out["reprojection_px_rms_mean"] = float(np.mean(rep))
        out["reprojection_px_rms_max"] = float(np.max(rep))
    return out

"""Fine printed patterns on a synthetic subject (a spec's ``subject.patterns``).

Detail finer than the avatar's vertices (about 1 cm apart): horizontal stripes on the top
(torso and upper arms), checks on the bottom (thighs and shins), a printed logo on the chest
and a face (eyes, brows, lips) on the head. Each is a multiplicative factor on the albedo,
a function of the world point a pixel sees (a solid texture), so that every view sees the
same print on the same point of the surface; the synthetic renderer multiplies its shaded
colour by it (shading is a factor too). Edges ramp over about a millimetre, a camera's blur.
"""

from __future__ import annotations

import numpy as np

from avatar_steps import body as body_mod

KINDS = ("stripes", "checks", "logo", "face")
STRIPE_PERIOD_M = 0.012  # 6 mm bands
CHECK_M = 0.02  # 2 cm squares
LOGO_SIDE_M = 0.16
_LOGO_PX = 256


def _ramp(s: np.ndarray, width: float) -> np.ndarray:
    """0..1 of a signed distance ``s`` (metres), a linear edge ``width`` wide."""
    return np.clip(0.5 + s / width, 0.0, 1.0)


def _logo() -> np.ndarray:
    """The printed logo, (256, 256) float 0..1 (1 printed): a ring and two letters."""
    import cv2

    img = np.zeros((_LOGO_PX, _LOGO_PX), np.uint8)
    c = _LOGO_PX // 2
    cv2.circle(img, (c, c), 110, 255, 18, cv2.LINE_AA)
    cv2.putText(img, "AS", (52, 160), cv2.FONT_HERSHEY_SIMPLEX, 3.2, 255, 14, cv2.LINE_AA)
    return img.astype(np.float32) / 255.0


def anchors(vertices: np.ndarray, parts: np.ndarray) -> dict:
    """Where the logo and the face sit: the torso's and the head's front (+Z) and centre."""
    P = body_mod.PARTS
    torso = vertices[parts == P.index("torso")]
    head = vertices[parts == P.index("head")]
    return {
        "chest": np.array([torso[:, 0].mean(), np.percentile(torso[:, 1], 70), torso[:, 2].max()]),
        "head": np.array([head[:, 0].mean(), np.percentile(head[:, 1], 55), head[:, 2].max()]),
    }


def factor(points: np.ndarray, labels: np.ndarray, kinds, where: dict) -> np.ndarray:
    """(N, 3) float32 albedo factors of world points (N, 3) on body parts ``labels`` (N,).

    ``where``: :func:`anchors` of the subject. Points of parts no pattern covers get 1.
    """
    P = body_mod.PARTS
    groups = {
        "top": [P.index(p) for p in ("torso", "l_upperarm", "r_upperarm")],
        "bottom": [P.index(p) for p in ("l_thigh", "r_thigh", "l_shin", "r_shin")],
    }
    out = np.ones((len(points), 3), np.float32)
    x, y, z = (points[:, i].astype(np.float64) for i in range(3))
    if "stripes" in kinds:
        on = np.isin(labels, groups["top"])
        s = np.sin(2 * np.pi * y[on] / STRIPE_PERIOD_M) * STRIPE_PERIOD_M / (2 * np.pi)
        a = _ramp(s, 0.001)[:, None]
        out[on] *= (a * np.array([1.25, 1.2, 1.1]) + (1 - a) * np.array([0.75, 0.8, 0.9])).astype(np.float32)
    if "checks" in kinds:
        on = np.isin(labels, groups["bottom"])
        q = np.stack([x[on], y[on], z[on]], 1) / CHECK_M
        # A solid checker: the parity of the cell, its edges ramped by the nearest cell face.
        par = np.floor(q).astype(np.int64).sum(1) % 2
        d = np.min(np.abs(q - np.rint(q)), axis=1) * CHECK_M
        a = np.where(par == 1, _ramp(d, 0.002), 1 - _ramp(d, 0.002))[:, None]
        out[on] *= (a * 1.3 + (1 - a) * 0.7).astype(np.float32)
    if "logo" in kinds:
        c = where["chest"]
        on = (labels == P.index("torso")) & (z > c[2] - 0.08)
        img = _logo()
        col = np.clip(((x[on] - c[0]) / LOGO_SIDE_M + 0.5) * _LOGO_PX, 0, _LOGO_PX - 1)
        row = np.clip((0.5 - (y[on] - c[1]) / LOGO_SIDE_M) * _LOGO_PX, 0, _LOGO_PX - 1)
        inside = (np.abs(x[on] - c[0]) < LOGO_SIDE_M / 2) & (np.abs(y[on] - c[1]) < LOGO_SIDE_M / 2)
        a = (_bilinear(img, row, col) * inside)[:, None]
        out[on] = out[on] * (1 - a) + a * np.array([1.6, 1.5, 0.4], np.float32)
    if "face" in kinds:
        c = where["head"]
        on = (labels == P.index("head")) & (z > c[2] - 0.06)
        fx, fy = x[on] - c[0], y[on] - c[1]
        dark = np.zeros(on.sum())
        for ex in (-0.032, 0.032):  # eyes and brows
            dark = np.maximum(dark, _ramp(1 - np.hypot((fx - ex) / 0.012, (fy - 0.012) / 0.006), 0.15))
            dark = np.maximum(dark, _ramp(1 - np.hypot((fx - ex) / 0.02, (fy - 0.032) / 0.003), 0.15))
        lips = _ramp(1 - np.hypot(fx / 0.024, (fy + 0.052) / 0.007), 0.15)
        f = out[on] * (1 - 0.8 * dark[:, None])
        f = f * (1 - lips[:, None]) + lips[:, None] * np.array([1.1, 0.45, 0.45], np.float32)
        out[on] = f
    return out


def _bilinear(img: np.ndarray, row: np.ndarray, col: np.ndarray) -> np.ndarray:
    """``img`` at fractional (row, col), bilinear (numpy: OpenCV's remap takes under 32 768 points a row)."""
    r0 = np.clip(np.floor(row).astype(int), 0, img.shape[0] - 2)
    c0 = np.clip(np.floor(col).astype(int), 0, img.shape[1] - 2)
    fr, fc = row - r0, col - c0
    top = img[r0, c0] * (1 - fc) + img[r0, c0 + 1] * fc
    bottom = img[r0 + 1, c0] * (1 - fc) + img[r0 + 1, c0 + 1] * fc
    return top * (1 - fr) + bottom * fr


def apply(rgb: np.ndarray, depth: np.ndarray, label: np.ndarray, cam, kinds, where: dict) -> np.ndarray:
    """A rendered view (H, W, 3) float 0..1 with the patterns printed on the subject's pixels.

    ``depth``: camera z (metres, inf off the subject); ``label``: body part per pixel.
    """
    rows, cols = np.nonzero(np.isfinite(depth))
    z = depth[rows, cols].astype(np.float64)
    ray = np.linalg.solve(cam.K, np.stack([cols, rows, np.ones_like(cols)]).astype(np.float64))
    Xc = ray * z
    X = (cam.R.T @ (Xc - cam.t[:, None])).T
    out = rgb.copy()
    out[rows, cols] = rgb[rows, cols] * factor(X, label[rows, cols], kinds, where)
    return out

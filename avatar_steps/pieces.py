"""The visual hull's separate pieces: phantoms, one body cut across, other bodies.

Plain arrays in: an occupancy grid (X, Y, Z) bool with +Y up and its voxel size in metres.
"""

from __future__ import annotations

import numpy as np

from avatar_steps.errors import SkeletonError

PHANTOM_FRACTION = 0.10


def main_body(occupancy: np.ndarray, vs: float) -> tuple[np.ndarray, list]:
    """The hull without its phantom volumes: detached parts under :data:`PHANTOM_FRACTION` of
    the largest part's volume (with a few views, the silhouettes' cones also meet where no body
    is). Returns the cleaned occupancy and the volumes (litres) removed."""
    from scipy.ndimage import label

    lab, n = label(occupancy, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        return occupancy, []
    vol = np.bincount(lab.ravel())[1:] * vs**3
    main = vol.max()
    small = np.nonzero(vol < PHANTOM_FRACTION * main)[0]
    keep = np.ones(n + 1, bool)
    keep[0] = False
    keep[small + 1] = False
    return keep[lab], sorted((float(v * 1000) for v in vol[small]), reverse=True)


STACKED_MARGIN_M = 0.05  # a piece over the body's footprint widened by this much is the same person
STACKED_GAP_M = 0.3  # ... when it lies wholly above or below the body, at most this far from it


def check_one_body(occupancy: np.ndarray, vs: float) -> None:
    """Refuse a hull made of several separate bodies (two people, a stray object).

    A piece wholly above or below the largest one (a gap of at most :data:`STACKED_GAP_M`) and
    over its footprint (seen from above, widened by :data:`STACKED_MARGIN_M`) is the same person
    cut across by its silhouettes (a garment the colour of the background carves a band out of
    the hull); any other piece is another body."""
    from scipy.ndimage import binary_dilation, label

    lab, n = label(occupancy, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        return
    vol = np.bincount(lab.ravel())[1:] * vs**3
    order = np.argsort(vol)[::-1]
    parts = vol[order]
    big = [i for i, v in zip(order[1:] + 1, parts[1:]) if v > max(0.02 * parts[0], 0.001)]
    r = max(1, int(round(STACKED_MARGIN_M / vs)))
    main = lab == order[0] + 1
    footprint = binary_dilation(main.any(axis=1), np.ones((2 * r + 1, 2 * r + 1), bool))

    def rows(piece):
        y = np.nonzero(piece.any(axis=(0, 2)))[0]
        return y[0], y[-1]

    lo, hi = rows(main)

    def stacked(piece) -> bool:
        a, b = rows(piece)
        gap = (lo - b - 1) if b < lo else (a - hi - 1) if a > hi else -1
        return 0 <= gap * vs <= STACKED_GAP_M and bool((footprint & piece.any(axis=1)).any())

    beside = [i for i in big if not stacked(lab == i)]
    if beside:
        others = np.sort(vol[np.array(big) - 1])[::-1]
        raise SkeletonError(
            "body",
            f"one person (the hull has {1 + len(others)} separate parts of "
            + ", ".join(f"{v * 1000:.1f}" for v in [parts[0], *others])
            + " litres)",
        )


def is_one_body(occupancy: np.ndarray, vs: float) -> bool:
    """Whether :func:`check_one_body` accepts the hull once its phantoms are dropped."""
    try:
        check_one_body(main_body(occupancy, vs)[0], vs)
    except SkeletonError:
        return False
    return True


def one_body_views(carve, cams, masks, options, min_views: int):
    """The views whose hull is one person: all of them, or all but the one that cuts the body.

    A garment the colour of the background plate, missed by one view's segmentation, can carve
    a cut through the whole hull, leaving pieces side by side that :func:`check_one_body`
    refuses as several bodies. Where the hull of all views is refused so, each view is left out
    in turn: of the views whose leaving out makes the others' hull one person, the one that adds
    the least volume is left out (the others carve nearly what all did). Separate bodies stay
    apart whichever single view is left out; one is never left out below ``min_views``, nor
    where the others would leave a side of the subject unseen (a gap between their azimuths over
    :data:`avatar_steps.criteria.MAX_AZIMUTH_GAP_DEG`, the check's ``views_one_sided``: 3 of 4
    views at right angles cannot tell the body's front from its back).

    ``carve(cams, masks, options)`` gives the :class:`avatar_steps.hull.Hull` of views
    (:func:`avatar_steps.pipeline.carve`). Returns (the hull, the indices of the views kept).
    """
    from avatar_steps.criteria import MAX_AZIMUTH_GAP_DEG, view_spread

    n = len(cams)
    every = list(range(n))
    h = carve(cams, masks, options)
    if n <= min_views or is_one_body(h.occupancy, h.grid.voxel_size):
        return h, every
    centre = h.grid.origin + (np.argwhere(h.occupancy).mean(axis=0) + 0.5) * h.grid.voxel_size
    found = []
    for k in every:
        keep = [i for i in every if i != k]
        if view_spread([cams[i] for i in keep], centre)["max_gap_deg"] > MAX_AZIMUTH_GAP_DEG:
            continue
        h_k = carve([cams[i] for i in keep], [masks[i] for i in keep], options)
        if is_one_body(h_k.occupancy, h_k.grid.voxel_size):  # its box, so its voxel size, may differ
            found.append((float(h_k.occupancy.sum() * h_k.grid.voxel_size**3), k, h_k, keep))
    if not found:
        return h, every
    _, _, h_k, keep = min(found, key=lambda f: f[:2])
    return h_k, keep

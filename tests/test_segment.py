"""Silhouettes by background subtraction against the renderer's true silhouettes."""

import numpy as np

from avatar_steps import io
from avatar_steps.dataset import Dataset, segment_views
from avatar_steps.silhouette import SegmentParams, clean_mask, segment


def test_segmentation_matches_truth(wolf_views):
    _, masks, truth = wolf_views
    ious = [(m & t).sum() / (m | t).sum() for m, t in zip(masks, truth)]
    assert min(ious) >= 0.98, ious


def test_shading_tolerated_more_than_colour():
    """A darker patch of the same colour (a shadow) is background; a new colour is subject."""
    plate = np.full((64, 64, 3), (120, 130, 125), np.uint8)
    img = plate.copy()
    img[5:25, 5:25] = (96, 104, 100)  # 20% darker: shading
    img[35:60, 35:60] = (150, 40, 40)  # red cloth
    m = segment(img, plate, SegmentParams())
    assert m[40:55, 40:55].all()
    assert not m[5:25, 5:25].any()


def test_largest_component_kept():
    m = np.zeros((50, 50), bool)
    m[5:30, 5:30] = True
    m[40:44, 40:44] = True
    out = clean_mask(m)
    assert out[10, 10] and not out[41, 41]


def test_hole_filling_is_skimages():
    """clean_mask fills holes as skimage's remove_small_holes does (4-connected background
    components up to hole_px pixels, frame-touching ones included), on random masks."""
    from skimage.morphology import remove_small_holes

    rng = np.random.default_rng(5)
    for trial in range(60):
        m = rng.random((40, 60)) < rng.uniform(0.3, 0.9)
        for hole_px in (0, 3, 40, 300):
            got = clean_mask(m, hole_px=hole_px, keep_fraction=0.0)
            want = m.copy() if hole_px == 0 else remove_small_holes(m, max_size=hole_px)
            assert np.array_equal(got, want), (trial, hole_px, int((got != want).sum()))


def test_given_masks_are_used(tmp_path, wolf):
    import shutil

    d = tmp_path / "w"
    shutil.copytree(wolf, d)
    ds = Dataset(d)
    cams = ds.cameras()
    given = np.zeros((cams[0].height, cams[0].width), bool)
    given[100:200, 50:150] = True
    io.write_mask(d / "masks" / f"{cams[0].id}.png", given)
    masks = segment_views(ds, cams[:2], SegmentParams())
    assert np.array_equal(masks[0], given)
    assert masks[1].sum() > 5000  # the other view is still segmented

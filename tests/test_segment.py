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


def _noisy(img, sigma, seed):
    rng = np.random.default_rng(seed)
    return np.clip(img + rng.normal(0, sigma, img.shape), 0, 255).astype(np.uint8)


def test_faint_garment_joined_to_the_subject():
    """A light shirt a few Lab units off a light plate (under the strong threshold, over the noise
    once averaged) is kept where it touches the strongly different subject, and only there."""
    plate = np.full((240, 200, 3), (178, 178, 172), np.float64)
    img = plate.copy()
    img[100:190, 40:80] = (40, 50, 90)  # trousers: strong
    img[30:100, 30:90] = (191, 191, 182)  # a light shirt, about 5 Lab units off the plate
    img[200:208, 150:158] = (191, 191, 182)  # the same colour, apart from the subject: background
    truth = np.zeros((240, 200), bool)
    truth[100:190, 40:80] = truth[30:100, 30:90] = True
    plate_n, img_n = _noisy(plate, 1.5, 1), _noisy(img, 1.5, 2)
    on = segment(img_n, plate_n, SegmentParams())
    off = segment(img_n, plate_n, SegmentParams(faint_threshold=0))
    iou = lambda m: (m & truth).sum() / (m | truth).sum()  # noqa: E731
    assert iou(on) >= 0.97 and iou(off) <= 0.6, (iou(on), iou(off))
    assert not on[200:208, 150:158].any()


def test_faint_test_off_where_the_plate_does_not_match():
    """A plate that differs from the empty scene by more than noise (here a strong, smooth drift
    over the whole background) turns the faint test off: the background is not flooded."""
    plate = np.full((200, 120, 3), (178, 178, 172), np.float64)
    img = plate.copy()
    img[100:190, 40:80] = (40, 50, 90)
    yy = np.linspace(0, 1, 200)[:, None, None]
    drift = img + 9.0 * np.sin(9 * yy) * np.array([1.0, 0.2, -0.6])  # a changed light, patchy
    m = segment(_noisy(drift, 1.5, 3), _noisy(plate, 1.5, 4), SegmentParams())
    truth = np.zeros((200, 120), bool)
    truth[100:190, 40:80] = True
    assert (m & ~truth).sum() < 200, (m & ~truth).sum()


def test_shadow_touching_the_feet_stays_background():
    """A shadow darkens the plate and changes nothing else: the faint test does not take it."""
    plate = np.full((240, 200, 3), (150, 150, 145), np.float64)
    img = plate.copy()
    img[60:190, 80:120] = (40, 50, 90)
    img[185:200, 120:170] *= 0.85  # a soft shadow on the floor beside the feet
    m = segment(_noisy(img, 1.5, 5), _noisy(plate, 1.5, 6), SegmentParams())
    assert not m[188:200, 125:170].any()


def test_hole_filling_is_scikit_images():
    """clean_mask fills holes as skimage.morphology.remove_small_holes does (4-connected
    background pieces of at most hole_px pixels, border ones included), by OpenCV."""
    import cv2
    from skimage.morphology import remove_small_holes

    from avatar_steps.silhouette import clean_mask

    rng = np.random.default_rng(5)
    for _ in range(20):
        m = cv2.GaussianBlur(rng.random((120, 90)).astype(np.float32), (0, 0), 2.0) > 0.5
        m[10:100, 20:70] = True
        m[rng.integers(12, 98, 40), rng.integers(22, 68, 40)] = False  # pin-holes
        for hole_px in (0, 5, 300):
            want = clean_mask(m, 0, 0.0)
            want = remove_small_holes(want, max_size=hole_px) if hole_px else want
            assert np.array_equal(clean_mask(m, hole_px, 0.0), want)

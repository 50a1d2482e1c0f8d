"""The reference body aligned to the estimated pose, and its renderings."""

import json

import numpy as np
import pytest
from conftest import POSES
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from avatar_steps import body, hull, reference, skeleton, slicing


@pytest.fixture(scope="module")
def neutral():
    return reference.make_reference()


def _ious(al, cams, masks):
    views = reference.render_views(al.vertices, al.faces, al.parts, cams)
    return np.array([reference.silhouette_iou(v.mask, m) for v, m in zip(views, masks)]), views


@pytest.fixture(scope="module")
def wolf_aligned(wolf_views, neutral):
    cams, masks, _ = wolf_views
    h = hull.visual_hull(cams, masks, 128)
    sl = slicing.track_blobs(slicing.slice_volume(h.occupancy, h.grid), h.grid.voxel_size)
    sk = skeleton.fit_skeleton(h.occupancy, h.grid, sl)
    return reference.align(neutral, sk.joints, sk.height)


def test_wolf_aligned_overlaps_the_subject(wolf_aligned, wolf_views, wolf):
    cams, masks, _ = wolf_views
    ious, _ = _ious(wolf_aligned, cams, masks)
    assert ious.mean() >= 0.85, ious
    truth = json.loads((wolf / "gt" / "joints.json").read_text())["joints"]
    assert np.mean(list(skeleton.joint_errors(wolf_aligned.joints, truth).values())) <= 0.06


@pytest.mark.parametrize("name", POSES)
def test_pose_specs_aligned(name, pose_fits, neutral):
    ds, _, sk = pose_fits[name]
    al = reference.align(neutral, sk.joints, sk.height)
    ious, _ = _ious(al, ds.cameras, ds.masks)
    assert ious.mean() >= 0.80, ious
    assert np.mean(list(skeleton.joint_errors(al.joints, ds.body.joints).values())) <= 0.06


@pytest.mark.parametrize("name", ["wolf", "step", "arms_raised"])
def test_posing_with_true_joints(name, pose_fits, wolf_views, wolf):
    """The reference at the subject's phenotype, posed by the subject's true joints, covers it."""
    import yaml
    from conftest import REPO

    spec = yaml.safe_load((REPO / "datasets_synthetic" / f"{name}.yaml").read_text())
    shape = [
        spec["subject"]["shape"].get(k, 0.5) for k in ("gender", "age", "muscle", "weight", "height", "proportions")
    ]
    if name == "wolf":
        cams, _, truth_masks = wolf_views
        joints = json.loads((wolf / "gt" / "joints.json").read_text())["joints"]
    else:
        ds = pose_fits[name][0]
        cams, truth_masks, joints = ds.cameras, ds.masks, ds.body.joints
    al = reference.align(reference.make_reference(shape), joints)
    ious, _ = _ious(al, cams, truth_masks)
    assert ious.mean() >= 0.95, ious


def _one_piece_per_part(faces, parts):
    """Pieces of each part on the body's surface; Anny's eyes and teeth are separate shells."""
    n = len(parts)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, shell = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False)
    surface = shell == np.bincount(shell).argmax()
    assert np.all(parts[~surface] == body.PARTS.index("head")), "eyes and teeth belong to the head"
    same = (parts[e[:, 0]] == parts[e[:, 1]]) & surface[e[:, 0]]
    g = coo_matrix((np.ones(same.sum()), (e[same, 0], e[same, 1])), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    return {body.PARTS[p]: len(np.unique(comp[(parts == p) & surface])) for p in range(len(body.PARTS))}


@pytest.mark.parametrize("faces", [None, 8554])
def test_part_labels_cover_every_vertex_in_one_piece_each(faces):
    ref = reference.make_reference(faces=faces)
    assert ref.parts.shape == (len(ref.vertices),)
    assert set(np.unique(ref.parts)) == set(range(len(body.PARTS)))
    pieces = _one_piece_per_part(ref.faces, ref.parts)
    assert all(v == 1 for v in pieces.values()), pieces
    if faces:
        assert abs(len(ref.faces) - faces) <= 0.01 * faces


def test_decimated_reference_aligns(wolf_views, wolf_aligned):
    cams, masks, _ = wolf_views
    small = reference.make_reference(faces=8554)
    al = reference.align(small, wolf_aligned.joints)
    ious, _ = _ious(al, cams, masks)
    assert ious.mean() >= 0.85


def test_renderings_are_consistent(wolf_aligned, wolf_views):
    cams, _, _ = wolf_views
    _, views = _ious(wolf_aligned, cams[:2], [np.zeros((c.height, c.width), bool) for c in cams[:2]])
    for c, v in zip(cams, views):
        on = v.mask
        assert np.all(v.part[on] >= 0) and np.all(v.part[~on] == -1)
        assert np.all(np.isinf(v.depth[~on]))
        # The nearest vertex of a pixel carries that pixel's part (away from part borders)
        # and lies at about that depth.
        vid = v.vertex[on]
        assert (wolf_aligned.parts[vid] == v.part[on]).mean() > 0.97
        _, z = c.project(wolf_aligned.vertices[vid])
        assert np.median(np.abs(z - v.depth[on])) < 0.01


def test_the_lean_render_is_the_full_ones_mask_and_depth(wolf_aligned, wolf_views):
    """Mask and depth alone come from a one-output program: the same pixels and depths as the
    full program's."""
    from avatar_steps.render import MeshRenderer

    cams, _, _ = wolf_views
    r = MeshRenderer(wolf_aligned.vertices, wolf_aligned.faces)
    for c in cams[:3]:
        full = r.render(c, shade=False)
        lean = r.render(c, shade=False, need=("depth",))
        assert lean.mask.sum() > 1000 and np.array_equal(lean.mask, full.mask)
        assert np.array_equal(lean.depth, full.depth) and lean.face is None
        assert np.array_equal(r.render(c, shade=False, need=("mask",)).mask, full.mask)
    r.release()

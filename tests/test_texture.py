"""The texture map: the atlas, the texel map, padding, and a bake against held-out views."""

import numpy as np
import pytest
import yaml
from conftest import REPO

HIRES = REPO / "datasets_synthetic" / "hires.yaml"


@pytest.fixture(scope="module")
def printed():
    """The hires subject (its prints) at half size, 512x1024, and its held-out views, in memory."""
    from avatar_steps import synthetic

    data = yaml.safe_load(HIRES.read_text())
    data["image"] = {"width": 512, "height": 1024}
    data["cameras"]["focal_px"] = data["cameras"]["focal_px"] / 2
    spec = synthetic.parse_spec(data, HIRES)
    held = synthetic.parse_spec(data, HIRES, heldout=True)
    return synthetic.render_spec(spec), synthetic.render_spec(held)


@pytest.fixture(scope="module")
def atlas_of(printed):
    from avatar_steps import texture

    ds, _ = printed
    return texture.uv_atlas(ds.body.vertices, ds.body.faces)


def test_the_atlas_keeps_the_mesh_and_is_deterministic(printed, atlas_of):
    from avatar_steps import texture

    ds, _ = printed
    V, F = ds.body.vertices, ds.body.faces
    a = atlas_of
    n = len(V)
    np.testing.assert_array_equal(a.vertex[:n], np.arange(n))
    assert n < len(a.vertex) < 2 * n  # seams split some vertices, not most
    np.testing.assert_array_equal(a.vertex[a.faces], F)  # the same triangles, in order
    assert a.uv.min() >= 0 and a.uv.max() <= 1
    b = texture.uv_atlas(V, F)
    np.testing.assert_array_equal(a.uv, b.uv)
    np.testing.assert_array_equal(a.faces, b.faces)


def test_texel_map_barycentrics_give_the_texel_centre(atlas_of):
    from avatar_steps import texture

    S = 512
    face, bary = texture.texel_map(atlas_of, S)
    on = face >= 0
    assert 0.3 < on.mean() < 0.95
    rows, cols = np.nonzero(on)
    b = np.c_[1 - bary[on].sum(1), bary[on]]
    uv = np.einsum("nk,nkd->nd", b, atlas_of.uv[atlas_of.faces[face[on]]])
    centre = np.c_[(cols + 0.5) / S, (rows + 0.5) / S]
    # Half-float barycentrics: well under a tenth of a texel off.
    assert np.abs(uv - centre).max() * S < 0.1
    assert (b > -0.01).all() and (b < -2e-3).mean() < 1e-4  # half floats; slivers a texel wide


def test_padding_copies_the_nearest_chart_texel():
    from avatar_steps import texture

    rng = np.random.default_rng(0)
    tex = rng.integers(0, 255, (40, 40, 3), dtype=np.uint8)
    on = np.zeros((40, 40), bool)
    on[5:15, 5:12] = True
    on[25:35, 20:38] = True
    out = texture.pad_charts(tex.copy(), on)
    np.testing.assert_array_equal(out[on], tex[on])
    rows, cols = np.nonzero(on)
    for r, c in [(0, 0), (20, 15), (39, 39), (16, 8), (30, 19)]:
        d = np.hypot(rows - r, cols - c)
        nearest = np.flatnonzero(d <= d.min() + 1e-9)
        # The distance transform's 3x3 mask is approximate: one of the nearest few texels.
        near = np.flatnonzero(d <= d.min() + 1.5)
        assert any((out[r, c] == tex[rows[i], cols[i]]).all() for i in near), (r, c, nearest)


def test_texels_no_view_sees_take_the_vertex_colours(printed, atlas_of):
    from avatar_steps import texture

    ds, _ = printed
    V, F = ds.body.vertices, ds.body.faces
    vc = np.tile(np.array([[10, 200, 30]], np.uint8), (len(V), 1))
    b = texture.bake(V, F, atlas_of, [], [], [], vc, size=256)
    assert b.seen == 0.0
    # Every texel, on the charts and between them (padding), is the vertex colour.
    assert (b.texture.reshape(-1, 3) == [10, 200, 30]).all()


def test_the_texture_beats_vertex_colours_in_heldout_views(printed, atlas_of):
    """On the true surface, so that only the colour differs: the prints (6 mm stripes, 2 cm
    checks, a logo, a face) survive in the texture and blur in the vertex colours."""
    from avatar_steps import color, texture

    ds, held = printed
    V, F = ds.body.vertices, ds.body.faces
    vc, _ = color.vertex_colors(V, F, ds.cameras, ds.images, ds.masks)
    b = texture.bake(V, F, atlas_of, ds.cameras, ds.images, ds.masks, vc, size=1024)
    assert b.seen > 0.9
    args = (held.cameras, held.images, held.backgrounds, held.masks)
    tex = texture.compare_textured(V, F, atlas_of, b.texture, *args)
    vert = color.compare_views(V, F, vc, *args)
    p_tex, s_tex = np.mean([t[0] for t in tex]), np.mean([t[1] for t in tex])
    p_vc = np.mean([v[1] for v in vert])
    assert p_tex >= p_vc + 3.0 and p_tex >= 30.0, (p_tex, p_vc)
    assert 0.8 < s_tex <= 1.0
    # The input views themselves come back (the same bake, the views it was made from).
    back = texture.compare_textured(V, F, atlas_of, b.texture, ds.cameras, ds.images, ds.backgrounds, ds.masks)
    assert np.mean([t[0] for t in back]) >= p_tex - 1.0

"""Same spec, same seed: the same bytes; the body model loads once per process."""

import hashlib

import numpy as np

from avatar_steps import body, hull, synthetic


def test_render_is_deterministic(wolf_spec_dict):
    d = dict(wolf_spec_dict)
    d["cameras"] = dict(d["cameras"], count=2)
    spec = synthetic.parse_spec(d, "w.yaml")
    a = synthetic.render_spec(spec)
    b = synthetic.render_spec(spec)
    for x, y in zip(a.images + a.backgrounds, b.images + b.backgrounds):
        assert np.array_equal(x, y)
    d["seed"] = d.get("seed", 0) + 1
    c = synthetic.render_spec(synthetic.parse_spec(d, "w.yaml"))
    assert not np.array_equal(a.images[0], c.images[0])  # the seed matters (noise)


def test_written_dataset_is_byte_identical(tmp_path, wolf_spec_dict, wolf):
    spec = synthetic.parse_spec(wolf_spec_dict, "wolf.yaml")
    out = tmp_path / "again"
    synthetic.write_dataset(synthetic.render_spec(spec), spec, out, synthetic.__file__ and "wolf.yaml")
    for f in sorted((wolf / "images").glob("*.png")) + sorted((wolf / "backgrounds").glob("*.png")):
        g = out / f.relative_to(wolf)
        assert hashlib.sha256(f.read_bytes()).digest() == hashlib.sha256(g.read_bytes()).digest(), f


def test_hull_is_deterministic(wolf_views):
    cams, masks, _ = wolf_views
    a = hull.visual_hull(cams, masks, 64)
    b = hull.visual_hull(cams, masks, 64)
    assert np.array_equal(a.occupancy, b.occupancy)


def test_body_model_loaded_once():
    assert body.model() is body.model()

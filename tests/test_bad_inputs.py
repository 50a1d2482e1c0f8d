"""Every bad input of the README's table: one clear line (file, field, expectation), exit 2,
no traceback, nothing half-written."""

import json
import shutil

import numpy as np
import pytest
import yaml
from conftest import REPO, WOLF_SPEC, run_cli


def _cams(d):
    return json.loads((d / "cameras.json").read_text())


def _set_cams(d, c):
    (d / "cameras.json").write_text(json.dumps(c))


def _meta(d, **change):
    m = yaml.safe_load((d / "dataset.yaml").read_text())
    m.update(change)
    (d / "dataset.yaml").write_text(yaml.safe_dump(m))


def _cam_edit(fn):
    def edit(d):
        c = _cams(d)
        fn(c["views"])
        _set_cams(d, c)

    return edit


def _spec(tmp, fn):
    s = yaml.safe_load(WOLF_SPEC.read_text())
    fn(s)
    p = tmp / "spec.yaml"
    p.write_text(yaml.safe_dump(s))
    return p


# (id, how the dataset is damaged, the substrings the one line must hold)
DATASET_CASES = [
    ("no dataset.yaml", lambda d: (d / "dataset.yaml").unlink(), ["dataset.yaml", "readable YAML"]),
    (
        "dataset.yaml not YAML",
        lambda d: (d / "dataset.yaml").write_text("name: [wolf\nviews: ]"),
        ["dataset.yaml", "valid YAML"],
    ),
    ("dataset.yaml a list", lambda d: (d / "dataset.yaml").write_text("- a\n- b\n"), ["dataset.yaml", "mapping"]),
    ("no views", lambda d: _meta(d, views=[]), ["dataset.yaml", "views"]),
    ("view id with a space", lambda d: _meta(d, views=["view 00"]), ["dataset.yaml", "views[0]"]),
    ("views repeated", lambda d: _meta(d, views=["view_00", "view_00"]), ["dataset.yaml", "views"]),
    ("no cameras, no turntable", lambda d: (d / "cameras.json").unlink(), ["cameras.json", "turntable"]),
    (
        "cameras.json truncated",
        lambda d: (d / "cameras.json").write_text((d / "cameras.json").read_text()[:200]),
        ["cameras.json", "valid JSON"],
    ),
    ("views not a list", lambda d: _set_cams(d, {"views": {"a": 1}}), ["cameras.json", "views"]),
    ("camera without K", _cam_edit(lambda v: v[0].pop("K")), ["cameras.json", "views[0].K", "required"]),
    (
        "NaN in K",
        _cam_edit(lambda v: v[3]["K"][1].__setitem__(1, float("nan"))),
        ["cameras.json", "views[3].K", "finite"],
    ),
    (
        "negative focal",
        _cam_edit(lambda v: v[2]["K"][0].__setitem__(0, -500.0)),
        ["cameras.json", "views[2].K", "positive"],
    ),
    (
        "K last row",
        _cam_edit(lambda v: v[1]["K"].__setitem__(2, [0, 0, 2])),
        ["cameras.json", "views[1].K", "last row"],
    ),
    (
        "R not a rotation",
        _cam_edit(lambda v: v[0]["R"][1].__setitem__(1, 3.0)),
        ["cameras.json", "views[0].R", "orthonormal"],
    ),
    (
        "R a reflection",
        _cam_edit(lambda v: v[0].__setitem__("R", (-np.array(v[0]["R"])).tolist())),
        ["cameras.json", "views[0].R", "det +1"],
    ),
    ("t of two numbers", _cam_edit(lambda v: v[5].__setitem__("t", [0.0, 1.0])), ["cameras.json", "views[5].t"]),
    (
        "camera ids repeated",
        _cam_edit(lambda v: v[1].__setitem__("id", "view_00")),
        ["cameras.json", "views[1].id", "unique"],
    ),
    ("a listed view without camera", _cam_edit(lambda v: v.pop(7)), ["cameras.json", "view_07"]),
    (
        "width not an integer",
        _cam_edit(lambda v: v[0].__setitem__("width", "wide")),
        ["cameras.json", "views[0].width"],
    ),
    (
        "an absurd image size",
        _cam_edit(lambda v: v[0].update(width=16000, height=16000)),
        ["cameras.json", "views[0].width", "GiB"],
    ),
    ("image missing", lambda d: (d / "images" / "view_04.png").unlink(), ["view_04", "image"]),
    (
        "image not decodable",
        lambda d: (d / "images" / "view_01.png").write_bytes(b"\x89PNG garbage"),
        ["view_01.png", "decodable"],
    ),
    (
        "image of the wrong size",
        lambda d: shutil.copy(REPO / "tests" / "data" / "small.png", d / "images" / "view_06.png"),
        ["view_06.png", "size 256x512"],
    ),
    ("background plate missing", lambda d: (d / "backgrounds" / "view_03.png").unlink(), ["view_03", "background"]),
    (
        "empty silhouette",
        lambda d: shutil.copy(d / "backgrounds" / "view_05.png", d / "images" / "view_05.png"),
        ["view_05.png", "silhouette"],
    ),
    (
        "given mask of the wrong size",
        lambda d: (
            (d / "masks").mkdir(),
            shutil.copy(REPO / "tests" / "data" / "small.png", d / "masks" / "view_02.png"),
        ),
        ["view_02.png", "mask", "size"],
    ),
    (
        "a camera looking away",
        _cam_edit(
            lambda v: v[0].update(
                R=(np.diag([-1.0, 1, -1]) @ np.array(v[0]["R"])).tolist(),
                t=(np.diag([-1.0, 1, -1]) @ np.array(v[0]["t"])).tolist(),
            )
        ),
        ["visual_hull"],
    ),
    (
        "turntable angles and views disagree",
        lambda d: (
            (d / "cameras.json").unlink(),
            _meta(d, turntable={"distance_m": 3, "camera_height_m": 1, "subject_height_m": 1.7, "angles_deg": [0, 90]}),
        ),
        ["dataset.yaml", "turntable.angles_deg"],
    ),
]


@pytest.fixture
def damaged(tmp_path, wolf):
    d = tmp_path / "ds"
    shutil.copytree(wolf, d)
    return d


def _one_line(rc, err, needles):
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert rc == 2, err[-2000:]
    assert len(lines) == 1 and "Traceback" not in err, err[-2000:]
    for n in needles:
        assert n in lines[0], (n, lines[0])


@pytest.mark.parametrize("name,damage,needles", DATASET_CASES, ids=[c[0] for c in DATASET_CASES])
def test_bad_dataset(name, damage, needles, damaged, tmp_path):
    damage(damaged)
    out = tmp_path / "out"
    rc, _, err = run_cli("reconstruct", damaged, out, "--resolution", "32")
    _one_line(rc, err, needles)
    assert not out.exists() or not any(p.is_file() and p.name.startswith(".") for p in out.rglob("*"))


SPEC_CASES = [
    ("spec: unknown field", lambda s: s.__setitem__("colour", 1), ["spec.yaml", "colour", "unknown field"]),
    (
        "spec: unknown bone",
        lambda s: s["subject"]["pose"].__setitem__("knee.L", [0, 0, 1]),
        ["spec.yaml", "subject.pose.knee.L"],
    ),
    ("spec: negative focal", lambda s: s["cameras"].__setitem__("focal_px", -3), ["spec.yaml", "cameras.focal_px"]),
    ("spec: absurd image size", lambda s: s["image"].__setitem__("width", 100000), ["spec.yaml", "image.width"]),
    (
        "spec: shape out of range",
        lambda s: s["subject"]["shape"].__setitem__("weight", 2.0),
        ["spec.yaml", "subject.shape.weight"],
    ),
]


@pytest.mark.parametrize("name,edit,needles", SPEC_CASES, ids=[c[0] for c in SPEC_CASES])
def test_bad_spec(name, edit, needles, tmp_path):
    out = tmp_path / "out"
    rc, _, err = run_cli("render", _spec(tmp_path, edit), out)
    _one_line(rc, err, needles)
    assert not out.exists()


def test_population_member_out_of_range(tmp_path):
    rc, _, err = run_cli("render", REPO / "datasets_synthetic" / "population.yaml", tmp_path / "o", "--member", "100")
    _one_line(rc, err, ["population.yaml", "population.count", "member"])


@pytest.mark.parametrize(
    "key,value,needles",
    [
        ("resolution", 64, ["resolution", "unknown field"]),
        ("datasets", [{"name": "w", "spec": "a.yaml", "path": "/x"}], ["datasets[0]", "exactly one of"]),
        ("views", [0], ["views[0]"]),
    ],
    ids=["config: unknown key", "config: spec and path", "config: zero views"],
)
def test_bad_config(key, value, needles, tmp_path):
    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    cfg[key] = value
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(cfg))
    rc, _, err = run_cli("validate-config", p)
    _one_line(rc, err, ["c.yaml", *needles])


def test_absurd_resolution_refused_up_front(damaged, tmp_path):
    rc, _, err = run_cli("reconstruct", damaged, tmp_path / "o", "--resolution", "4096")
    _one_line(rc, err, ["--resolution", "1024", "128.0 GiB"])


def test_stage_inputs(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    rc, _, err = run_cli("skeleton", run)
    _one_line(rc, err, ["slices.json"])
    (run / "hull.npz").write_bytes(b"not a zip")
    rc, _, err = run_cli("slices", run)
    _one_line(rc, err, ["hull.npz", "readable"])
    np.savez(run / "hull.npz", occupancy=np.zeros((4, 4, 4), np.uint8), origin=np.zeros(3), voxel_size=0.1)
    rc, _, err = run_cli("slices", run)
    _one_line(rc, err, ["hull.npz", "non-empty hull"])
    from avatar_steps import io

    io.write_ply(
        run / "aligned.ply",
        np.array([[0, 0, 0], [1, 0, np.nan], [0, 1, 0]]),
        np.array([[0, 1, 2]]),
        vertex_attributes={"part": np.zeros(3, np.int32)},
    )
    (run / "cameras.json").write_text(json.dumps({"views": []}))
    rc, _, err = run_cli("render-reference", run)
    _one_line(rc, err, ["aligned.ply", "finite"])
    (run / "aligned.json").write_text(
        json.dumps(
            {
                "shape": [0.5] * 6,
                "body_pose": [[0, 0, 0]] * 3,
                "scale": 1.0,
                "rotation": np.eye(3).tolist(),
                "translation": [0, 0, 0],
            }
        )
    )
    rc, _, err = run_cli("fit", run)
    _one_line(rc, err, ["aligned.json", "body_pose", "(64, 3)"])
    (run / "x.glb").write_bytes(b"glTF nonsense")
    rc, _, err = run_cli("animate", run / "x.glb", run / "o.png")
    _one_line(rc, err, ["x.glb"])

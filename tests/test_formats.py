"""Camera formats: export and import round trips that reconstruct identically, hand-laid files of
each format, undistortion, masks of other tools and the convention self-check."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from avatar_steps import capture, cli, convention, formats, io
from avatar_steps.cameras import Camera
from avatar_steps.dataset import Dataset
from avatar_steps.errors import InputError
from avatar_steps.pipeline import Options, run_pipeline

# The fit at its old bound of 12 iterations: wolf at 64^3 runs on by the 1 % rule, and its last,
# heavily damped steps move along a nearly flat valley of the cost, where the cameras' 1e-9
# round-trip differences move a vertex 0.23 mm (cost 1339.44476 against 1339.44473, the same 37
# evaluations). No free-form layer: a fitted vertex 0.05 mm away can fall in or out of the
# outline's band, which moves it by up to its 2 px step (7 to 10 mm at 64^3, 192 of 13 718
# vertices over 1 mm, the fit itself within 0.05 mm). Twelve iterations and the fitted body compare
# what the formats carry.
OPTIONS = Options(resolution=64, iterations=12, freeform=0)


def run(*args):
    """The command line in this process: (status, stderr)."""
    import contextlib
    import io as pyio

    err = pyio.StringIO()
    with contextlib.redirect_stderr(err):
        rc = cli.main([str(a) for a in args])
    return rc, err.getvalue()


@pytest.fixture(scope="module")
def original(wolf):
    return run_pipeline(Dataset(wolf), OPTIONS)


def import_back(tmp_path, wolf, fmt, *extra):
    exported = tmp_path / "exported"
    rc, err = run("export-cameras", wolf, fmt, exported, "--images", *extra)
    assert rc == 0, err
    source = exported / "transforms.json" if fmt == "nerfstudio" else exported
    back = tmp_path / "back"
    rc, err = run("import", fmt, source, back, "--backgrounds", wolf / "backgrounds", "--up", "+y", "--floor", "0")
    assert rc == 0, err
    return exported, back


@pytest.mark.parametrize(
    "fmt,extra", [("colmap", ()), ("colmap", ("--binary",)), ("nerfstudio", ()), ("easymocap", ())]
)
def test_round_trip_reconstructs_the_same(tmp_path, wolf, original, fmt, extra):
    exported, back = import_back(tmp_path, wolf, fmt, *extra)
    a, b = io.read_cameras(wolf / "cameras.json"), io.read_cameras(back / "cameras.json")
    assert [c.id for c in a] == [c.id for c in b]
    for x, y in zip(a, b):
        assert np.abs(x.K - y.K).max() < 1e-9 and np.abs(x.R - y.R).max() < 1e-9 and np.abs(x.t - y.t).max() < 1e-9
    rec = run_pipeline(Dataset(back), OPTIONS)
    assert np.array_equal(rec.hull.occupancy, original.hull.occupancy)
    assert np.allclose(rec.hull.grid.origin, original.hull.grid.origin, atol=1e-9)
    assert np.abs(rec.vertices - original.vertices).max() < 1e-4  # every vertex within 0.1 mm
    if fmt == "colmap":  # the format's own reader
        import pycolmap

        model = pycolmap.Reconstruction(str(exported / "sparse" / "0"))
        assert model.num_images() == len(a)
        im = model.images[1]
        assert im.name == "view_00.png" and model.cameras[im.camera_id].model.name == "SIMPLE_PINHOLE"
        f, cx, cy = model.cameras[im.camera_id].params
        assert (f, cx, cy) == (a[0].K[0, 0], a[0].K[0, 2] + 0.5, a[0].K[1, 2] + 0.5)  # corner origin
        assert np.allclose(im.cam_from_world().matrix(), np.hstack([a[0].R, a[0].t[:, None]]), atol=1e-12)


def test_nerfstudio_file_laid_out_by_hand(tmp_path):
    """nerfstudio's documented layout: shared intrinsics at the top level, camera-to-world in
    OpenGL axes, pixel centres at +0.5. A camera at (0, 1, 3) looking down -Z (identity rotation
    in OpenGL axes) sees the world point (0, 1, 0) at its principal point and (0, 1.5, 0) above it."""
    (tmp_path / "images").mkdir()
    for n in ("a", "b"):
        io.write_png(tmp_path / "images" / f"frame_{n}.png", np.zeros((40, 60, 3), np.uint8))
    c2w_a = [[1, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, 3], [0, 0, 0, 1]]
    c2w_b = [[0, 0, 1, 3], [0, 1, 0, 1], [-1, 0, 0, 0], [0, 0, 0, 1]]  # at +X, looking down -X
    data = {
        "camera_model": "OPENCV",
        "fl_x": 50.0,
        "fl_y": 52.0,
        "cx": 30.0,
        "cy": 20.0,
        "w": 60,
        "h": 40,
        "k1": 0.0,
        "k2": 0.0,
        "p1": 0.0,
        "p2": 0.0,
        "frames": [
            {"file_path": "./images/frame_a.png", "transform_matrix": c2w_a},
            {"file_path": "./images/frame_b.png", "transform_matrix": c2w_b, "fl_x": 70.0, "fl_y": 70.0},
        ],
    }
    io.write_json(tmp_path / "transforms.json", data)
    views = formats.read_nerfstudio(tmp_path / "transforms.json", io.read_json)
    a, b = views[0].camera, views[1].camera
    assert a.id == "frame_a" and views[0].image.is_file()
    assert np.allclose(a.center, [0, 1, 3]) and np.allclose(b.center, [3, 1, 0])
    uv, z = a.project(np.array([[0, 1, 0], [0, 1.5, 0]]))
    assert np.allclose(uv[0], [29.5, 19.5]) and z[0] == pytest.approx(3)  # cx - 0.5: centres at integers
    assert uv[1, 1] == pytest.approx(19.5 - 52 * 0.5 / 3)  # up in the world is up in the image
    assert b.K[0, 0] == 70 and a.K[1, 1] == 52  # a frame's own intrinsics win
    uv, z = b.project(np.array([[0, 1, 0], [0, 1, 1]]))
    assert np.allclose(uv[0], [29.5, 19.5]) and uv[1, 0] < 29.5  # +Z is on the left seen from +X
    out = formats.nerfstudio_json([a, b], ["./images/frame_a.png", "./images/frame_b.png"])
    assert np.allclose(out["frames"][0]["transform_matrix"], c2w_a) and np.allclose(
        out["frames"][1]["transform_matrix"], c2w_b
    )
    fr = out["frames"][0]
    assert set(fr) >= {"file_path", "transform_matrix", "fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "p1", "p2"}
    assert (fr["cx"], fr["cy"], fr["w"], fr["h"]) == (30.0, 20.0, 60, 40)


def test_colmap_text_models_written_by_hand(tmp_path):
    """The five camera models in COLMAP's text layout (without rigs/frames, as older COLMAP writes)."""
    (tmp_path / "cameras.txt").write_text(
        "# Camera list\n1 SIMPLE_PINHOLE 60 40 50 30 20\n2 PINHOLE 60 40 50 52 31 21\n"
        "3 SIMPLE_RADIAL 60 40 50 30 20 -0.1\n4 RADIAL 60 40 50 30 20 -0.1 0.02\n"
        "5 OPENCV 60 40 50 52 30 20 -0.1 0.02 0.001 -0.002\n"
    )
    q = "0.7071067811865476 0 0.7071067811865476 0"  # 90 degrees about +Y (QW QX QY QZ)
    lines = ["# Image list"] + [f"{i} {q} 0.1 0.2 3 {i} img{i}.jpg\n" for i in range(1, 6)]
    (tmp_path / "images.txt").write_text("\n".join(lines) + "\n")
    (tmp_path / "points3D.txt").write_text("")
    views = formats.read_colmap(tmp_path)
    cams = [v.camera for v in views]
    assert [c.id for c in cams] == ["img1", "img2", "img3", "img4", "img5"]
    assert np.allclose(cams[0].K, [[50, 0, 29.5], [0, 50, 19.5], [0, 0, 1]]) and cams[0].dist is None
    assert np.allclose(cams[1].K, [[50, 0, 30.5], [0, 52, 20.5], [0, 0, 1]])
    assert np.allclose(cams[2].dist, [-0.1, 0, 0, 0, 0]) and np.allclose(cams[3].dist, [-0.1, 0.02, 0, 0, 0])
    assert np.allclose(cams[4].dist, [-0.1, 0.02, 0.001, -0.002, 0])
    assert np.allclose(cams[0].R, [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]) and np.allclose(cams[0].t, [0.1, 0.2, 3])
    formats.write_colmap(cams, [f"img{i}.jpg" for i in range(1, 6)], tmp_path / "again")
    again = [v.camera for v in formats.read_colmap(tmp_path / "again")]
    for x, y in zip(cams, again):
        assert np.allclose(x.K, y.K) and np.allclose(x.R, y.R) and (x.dist is None) == (y.dist is None)
        assert x.dist is None or np.allclose(x.dist, y.dist)


def test_distorted_capture_reconstructs_as_the_undistorted_one(tmp_path, wolf, original):
    """k1 = -0.2 on the renders (images and plates), imported with its coefficients: the avatar's
    surface error stays within 10 % of the undistorted set's."""
    from avatar_steps import evaluate

    ds = Dataset(wolf)
    src = tmp_path / "src"
    dist = [Camera(c.id, c.width, c.height, c.K, c.R, c.t, np.array([-0.2, 0, 0, 0, 0])) for c in ds.cameras()]
    for c in dist:
        for sub, p in (("images", ds.image_path(c.id)), ("backgrounds", ds.background_path(c.id))):
            io.write_png(src / sub / f"{c.id}.png", capture.distort(c, io.read_image(p)))
    formats.write_colmap(dist, [f"{c.id}.png" for c in dist], src / "sparse" / "0")
    back = tmp_path / "back"
    rc, err = run("import", "colmap", src, back, "--backgrounds", src / "backgrounds", "--up", "+y", "--floor", "0")
    assert rc == 0, err
    assert io.read_cameras(back / "cameras.json")[0].dist is None  # undistorted into the dataset
    assert io.read_image(src / "images" / "view_00.png").shape == (512, 256, 3)  # originals untouched
    gv, gf, _, _ = io.read_mesh(wolf / "gt" / "mesh.ply")
    rec = run_pipeline(Dataset(back), OPTIONS)
    err_dist = evaluate.surface_metrics(rec.vertices, rec.aligned.faces, gv, gf)["surface_mean_m"]
    err_orig = evaluate.surface_metrics(original.vertices, original.aligned.faces, gv, gf)["surface_mean_m"]
    assert err_dist <= 1.1 * err_orig, (err_dist, err_orig)
    # The coefficients matter: the same images read as pinhole ones give a worse avatar.
    formats.write_colmap(ds.cameras(), [f"{c.id}.png" for c in dist], src / "sparse" / "0")
    rc, err = run(
        "import", "colmap", src, tmp_path / "pin", "--backgrounds", src / "backgrounds", "--up", "+y", "--floor", "0"
    )
    assert rc == 0, err
    rec = run_pipeline(Dataset(tmp_path / "pin"), OPTIONS)
    err_pin = evaluate.surface_metrics(rec.vertices, rec.aligned.faces, gv, gf)["surface_mean_m"]
    assert err_pin > 1.3 * err_orig, (err_pin, err_orig)


@pytest.fixture(scope="module")
def truth(wolf):
    cams = Dataset(wolf).cameras()
    return cams, [io.read_mask(wolf / "gt" / "masks" / f"{c.id}.png") for c in cams]


MADE = {  # the mistake made on purpose -> the reading that undoes it
    "c2w": "c2w",
    "gl": "gl",
    "transpose": "transpose",
    "pixel_corner": "pixel_centre",
    "pixel_centre": "pixel_corner",
}


@pytest.mark.parametrize("code", list(MADE))
def test_each_mistake_is_named(truth, code):
    cams, masks = truth
    found = convention.self_check(convention.fix(cams, MADE[code]), masks)
    assert found is not None and found.code == code, found
    line = found.message()
    assert "\n" not in line and line.startswith("cameras: looks like ") and convention.MISTAKES[code][1] in line


def test_degrees_are_named_and_a_correct_import_gives_no_message(truth):
    cams, masks = truth
    rv = [cv2.Rodrigues(c.R)[0].ravel() for c in cams]
    assert convention.self_check(cams, masks, rotvecs=rv) is None
    deg = [np.rad2deg(r) for r in rv]  # written in degrees, read as radians
    bad = [Camera(c.id, c.width, c.height, c.K, cv2.Rodrigues(d.reshape(3, 1))[0], c.t) for c, d in zip(cams, deg)]
    found = convention.self_check(bad, masks, rotvecs=deg)
    assert found.code == "degrees" and "re-run with --degrees" in found.message()


def test_import_names_the_mistake_and_its_flag_fixes_it(tmp_path, wolf):
    """EasyMocap extri.yml written with camera-to-world matrices (no R_ vector): import refuses in
    one line naming --c2w, and with --c2w gives the original cameras."""
    cams = Dataset(wolf).cameras()
    src = tmp_path / "src"
    inv = convention.fix(cams, "c2w")
    formats.write_easymocap(inv, src)
    fs = cv2.FileStorage(str(src / "extri.yml"), cv2.FILE_STORAGE_WRITE)
    fs.startWriteStruct("names", cv2.FileNode_SEQ)
    for c in inv:
        fs.write("", c.id)
    fs.endWriteStruct()
    for c in inv:
        fs.write(f"Rot_{c.id}", c.R)
        fs.write(f"T_{c.id}", c.t.reshape(3, 1))
    fs.release()
    for c in cams:
        (src / "images" / c.id).mkdir(parents=True)
        shutil.copyfile(wolf / "images" / f"{c.id}.png", src / "images" / c.id / "000000.png")
    common = ["--backgrounds", wolf / "backgrounds", "--up", "+y", "--floor", "0"]
    rc, err = run("import", "easymocap", src, tmp_path / "bad", *common)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and not (tmp_path / "bad").exists()
    assert "cameras: looks like camera-to-world matrices read as world-to-camera; re-run with --c2w" in err
    rc, err = run("import", "easymocap", src, tmp_path / "good", *common, "--c2w")
    assert rc == 0, err
    for x, y in zip(cams, io.read_cameras(tmp_path / "good" / "cameras.json")):
        assert np.allclose(x.R, y.R, atol=1e-9) and np.allclose(x.t, y.t, atol=1e-9)


def test_check_reports_the_convention(tmp_path, wolf):
    bad = tmp_path / "bad"
    shutil.copytree(wolf, bad)
    io.write_cameras(bad / "cameras.json", convention.fix(Dataset(wolf).cameras(), "gl"))
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "avatar_steps", "check", str(bad)], capture_output=True, text=True)
    assert p.returncode == 3
    assert "unusable: convention: looks like OpenGL camera axes" in p.stdout and "--gl-axes" in p.stdout


def test_masks_of_other_tools(tmp_path):
    m = np.zeros((20, 30), bool)
    m[5:15, 10:20] = True
    files = {
        "255.png": np.where(m, 255, 0).astype(np.uint8),
        "01.png": m.astype(np.uint8),
        "alpha.png": np.dstack([np.full((20, 30, 3), 90, np.uint8), np.where(m, 255, 0).astype(np.uint8)]),
        "key.png": np.where(m[..., None], [200, 30, 40], [0, 255, 0]).astype(np.uint8),
    }
    for name, a in files.items():
        cv2.imwrite(str(tmp_path / name), a)
    for name in files:
        key = (0, 255, 0) if name == "key.png" else None  # green background (R, G, B)
        assert np.array_equal(capture.read_any_mask(tmp_path / name, (30, 20), key), m), name
    with pytest.raises(InputError, match="size 31x20 as its image"):
        capture.read_any_mask(tmp_path / "255.png", (31, 20))


def test_world_frame_estimated(tmp_path, wolf):
    """A COLMAP export of wolf turned to +Z up, in centimetres, its floor 50 cm up: the import
    finds the up axis and the floor from the cameras and silhouettes, with --scale 0.01."""
    cams = Dataset(wolf).cameras()
    Q = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # +Y -> +Z
    moved = capture.transform(cams, Q, 100.0, [0, 0, 50.0])
    src = tmp_path / "src"
    formats.write_colmap(moved, [f"{c.id}.png" for c in moved], src / "sparse" / "0")
    shutil.copytree(wolf / "images", src / "images")
    rc, err = run("import", "colmap", src, tmp_path / "back", "--backgrounds", wolf / "backgrounds", "--scale", "0.01")
    assert rc == 0, err
    assert "estimated from the cameras" in err and "lowest point of the silhouettes' hull" in err
    back = io.read_cameras(tmp_path / "back" / "cameras.json")
    for x, y in zip(cams, back):
        assert np.allclose(x.R, y.R, atol=1e-6) and np.abs(x.center - y.center).max() < 0.02  # within 2 cm


def test_readme_worked_example_runs_as_written(tmp_path):
    """The README's block between its worked-example markers, run by bash from the repository."""
    import os
    import subprocess

    from conftest import REPO

    text = (REPO / "README.md").read_text()
    block = text.split("<!-- worked-example -->\n", 1)[1].split("<!-- /worked-example -->", 1)[0]
    assert block.startswith("```sh\n") and block.rstrip().endswith("```")
    script = block.strip().removeprefix("```sh").removesuffix("```")
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    p = subprocess.run(["bash", "-e", "-c", script], cwd=REPO, env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    (w,) = [d for d in tmp_path.iterdir() if d.is_dir()]
    assert (w / "run" / "avatar.glb").is_file() and io.read_json(w / "run" / "run.json")["complete"] is True
    truth = io.read_cameras(w / "wolf" / "cameras.json")
    a, b = io.read_cameras(w / "mine" / "cameras.json"), io.read_cameras(w / "mine2" / "cameras.json")
    for x, y, z in zip(truth, a, b):
        assert np.allclose(y.R, z.R, atol=1e-9) and np.allclose(y.t, z.t, atol=1e-9)  # both formats agree
        assert np.allclose(x.R, y.R, atol=1e-6) and np.abs(x.center - y.center).max() < 0.01  # floor found


def test_half_pixel_is_a_warning(tmp_path, wolf):
    """A COLMAP model whose principal points are half a pixel off (cx, cy written as centre-origin):
    imported with a one-line warning naming --pixel-corner, recorded in import.json."""
    cams = convention.fix(Dataset(wolf).cameras(), "pixel_centre")  # +0.5 as read
    src = tmp_path / "src"
    formats.write_colmap(cams, [f"{c.id}.png" for c in cams], src / "sparse" / "0")  # cx + 1 in the file
    shutil.copytree(wolf / "images", src / "images")
    rc, err = run(
        "import", "colmap", src, tmp_path / "ds", "--backgrounds", wolf / "backgrounds", "--up", "+y", "--floor", "0"
    )
    assert rc == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "looks like a corner-origin principal point" in warnings[0]
    assert "re-run with --pixel-corner" in warnings[0]
    assert io.read_json(tmp_path / "ds" / "import.json")["self_check"] == "pixel_corner"


def _colmap_fisheye(d):
    formats.write_colmap(
        [Camera("a", 60, 40, np.array([[50, 0, 29.5], [0, 50, 19.5], [0, 0, 1.0]]), np.eye(3), np.zeros(3))],
        ["a.png"],
        d,
    )
    text = (
        (d / "cameras.txt")
        .read_text()
        .replace("SIMPLE_PINHOLE 60 40 50 30 20", "OPENCV_FISHEYE 60 40 50 50 30 20 0 0 0 0")
    )
    (d / "cameras.txt").write_text(text)
    return d, "camera 1 (OPENCV_FISHEYE): a model SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL or OPENCV"


def _nerf_no_matrix(d):
    io.write_json(
        d / "transforms.json", {"fl_x": 50, "cx": 30, "cy": 20, "w": 60, "h": 40, "frames": [{"file_path": "a.png"}]}
    )
    return d / "transforms.json", "frames[0].transform_matrix: a 4 x 4 camera-to-world matrix of numbers"


def _nerf_wrong_size(d):
    io.write_png(d / "a.png", np.zeros((40, 61, 3), np.uint8))
    M = np.eye(4).tolist()
    io.write_json(
        d / "transforms.json",
        {"fl_x": 50, "cx": 30, "cy": 20, "w": 60, "h": 40, "frames": [{"file_path": "a.png", "transform_matrix": M}]},
    )
    return d / "transforms.json", "image: size 60x40 as its camera (found 61x40)"


def _easymocap_no_extri(d):
    formats.write_easymocap([Camera("a", 60, 40, np.eye(3) * [50, 50, 1], np.eye(3), np.zeros(3))], d)
    (d / "extri.yml").unlink()
    return d, "extri.yml: (file): EasyMocap's intri.yml and extri.yml"


@pytest.mark.parametrize(
    "fmt,make",
    [
        ("colmap", _colmap_fisheye),
        ("nerfstudio", _nerf_no_matrix),
        ("nerfstudio", _nerf_wrong_size),
        ("easymocap", _easymocap_no_extri),
    ],
)
def test_bad_sources_are_one_line(tmp_path, fmt, make):
    src = tmp_path / "src"
    src.mkdir()
    source, expected = make(src)
    rc, err = run("import", fmt, source, tmp_path / "ds", "--backgrounds", src)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and expected in err, err
    assert not (tmp_path / "ds").exists()


def test_easymocap_frames_and_mixed_masks(tmp_path, wolf):
    """EasyMocap's images/<camera>/<frame>: the first frame by default, --frame picks one; masks of
    another tool (alpha channel) for some views, background plates for the others."""
    cams = Dataset(wolf).cameras()
    src = tmp_path / "src"
    formats.write_easymocap(cams, src)
    for i, c in enumerate(cams):
        (src / "images" / c.id).mkdir(parents=True)
        shutil.copyfile(wolf / "images" / f"{c.id}.png", src / "images" / c.id / "000003.png")
        io.write_png(src / "images" / c.id / "000007.png", np.zeros((c.height, c.width, 3), np.uint8))
        if i % 2 == 0:  # an RGBA cut-out of the subject
            m = io.read_mask(wolf / "gt" / "masks" / f"{c.id}.png")
            rgba = np.dstack([np.full(m.shape + (3,), 128, np.uint8), np.where(m, 255, 0).astype(np.uint8)])
            (src / "masks" / c.id).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(src / "masks" / c.id / "000003.png"), rgba)
    views = formats.read_easymocap(src, frame="000007")
    assert [v.image.name for v in views] == ["000007.png"] * len(cams)
    rc, err = run(
        "import", "easymocap", src, tmp_path / "ds", "--backgrounds", wolf / "backgrounds", "--up", "+y", "--floor", "0"
    )
    assert rc == 0, err
    record = io.read_json(tmp_path / "ds" / "import.json")["views"]
    assert [record[c.id]["silhouette"] for c in cams] == ["mask", "background plate"] * (len(cams) // 2)
    assert all(record[c.id]["image"].endswith("000003.png") for c in cams)
    ds = Dataset(tmp_path / "ds")
    assert [ds.mask_path(c.id) is not None for c in cams] == [True, False] * (len(cams) // 2)
    assert np.array_equal(
        io.read_mask(ds.mask_path(cams[0].id)), io.read_mask(wolf / "gt" / "masks" / f"{cams[0].id}.png")
    )


def test_export_keeps_a_foreign_folder(tmp_path, wolf):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    rc, err = run("export-cameras", wolf, "colmap", tmp_path / "mine")
    assert rc == 2 and "an earlier one to replace whole" in err
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize("where", ["source", "inside"])
def test_import_never_writes_into_its_source(tmp_path, wolf, where):
    exported = tmp_path / "exported"
    assert run("export-cameras", wolf, "colmap", exported, "--images")[0] == 0
    before = sorted(p.relative_to(exported) for p in exported.rglob("*"))
    out = exported if where == "source" else exported / "images" / "ds"
    rc, err = run("import", "colmap", exported, out, "--backgrounds", wolf / "backgrounds")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "(output)" in err, err
    assert sorted(p.relative_to(exported) for p in exported.rglob("*")) == before


def test_import_names_degrees(tmp_path, wolf):
    """extri.yml with R_<id> written in degrees: import names --degrees; with it, the right cameras."""
    cams = Dataset(wolf).cameras()
    src = tmp_path / "src"
    formats.write_easymocap(cams, src)
    fs = cv2.FileStorage(str(src / "extri.yml"), cv2.FILE_STORAGE_WRITE)
    fs.startWriteStruct("names", cv2.FileNode_SEQ)
    for c in cams:
        fs.write("", c.id)
    fs.endWriteStruct()
    for c in cams:
        fs.write(f"R_{c.id}", np.rad2deg(cv2.Rodrigues(c.R)[0]))
        fs.write(f"T_{c.id}", c.t.reshape(3, 1))
    fs.release()
    for c in cams:
        (src / "images" / c.id).mkdir(parents=True)
        shutil.copyfile(wolf / "images" / f"{c.id}.png", src / "images" / c.id / "000000.png")
    common = ["--backgrounds", wolf / "backgrounds", "--up", "+y", "--floor", "0"]
    rc, err = run("import", "easymocap", src, tmp_path / "bad", *common)
    assert rc == 2 and "looks like rotation vectors in degrees read as radians; re-run with --degrees" in err, err
    rc, err = run("import", "easymocap", src, tmp_path / "good", *common, "--degrees")
    assert rc == 0, err
    for x, y in zip(cams, io.read_cameras(tmp_path / "good" / "cameras.json")):
        assert np.allclose(x.R, y.R, atol=1e-9)


def test_original_nerf_layout(tmp_path):
    """The original NeRF sets: camera_angle_x, no w/h/cx/cy, file_path without ".png"."""
    (tmp_path / "train").mkdir()
    io.write_png(tmp_path / "train" / "r_0.png", np.zeros((40, 60, 3), np.uint8))
    M = [[1, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, 3], [0, 0, 0, 1]]
    io.write_json(
        tmp_path / "transforms.json",
        {"camera_angle_x": 0.5, "frames": [{"file_path": "./train/r_0", "transform_matrix": M}]},
    )
    (v,) = formats.read_nerfstudio(tmp_path, io.read_json)
    c = v.camera
    assert (c.id, c.width, c.height, v.image.name) == ("r_0", 60, 40, "r_0.png")
    assert c.K[0, 0] == pytest.approx(30 / np.tan(0.25)) and c.K[1, 1] == c.K[0, 0]
    assert (c.K[0, 2], c.K[1, 2]) == (29.5, 19.5)
    scaled = {
        "camera_angle_x": 0.5,
        "frames": [{"file_path": "./train/r_0", "transform_matrix": (2 * np.array(M)).tolist()}],
    }
    io.write_json(tmp_path / "transforms.json", scaled)
    with pytest.raises(InputError, match=r"frames\[0\].transform_matrix: a rotation in its first three columns"):
        formats.read_nerfstudio(tmp_path, io.read_json)


def test_files_found_by_id_or_image_name(tmp_path):
    from avatar_steps.steps.importers import _find

    sv = formats.Source(Camera("img", 60, 40, np.eye(3), np.eye(3), np.zeros(3)), tmp_path / "x" / "img.jpg")
    assert _find(tmp_path, sv) is None
    (tmp_path / "img.jpg.png").write_bytes(b"")  # COLMAP's mask name
    assert _find(tmp_path, sv) == tmp_path / "img.jpg.png"
    (tmp_path / "img.png").write_bytes(b"")  # the view id first
    assert _find(tmp_path, sv) == tmp_path / "img.png"


def test_ply_bytes_and_arrays_are_trimeshs(tmp_path):
    """The project's PLY layout is packed by NumPy into the bytes trimesh wrote (the synthetic
    sets' digests are pinned) and unpacked into the arrays trimesh reads; any other PLY (ASCII,
    quads) is read by trimesh."""
    import trimesh

    from avatar_steps import io, ply

    rng = np.random.default_rng(3)
    V, F = rng.random((50, 3)), rng.integers(0, 50, (80, 3))
    C, part = rng.integers(0, 256, (50, 3)).astype(np.uint8), rng.integers(-1, 15, 50).astype(np.int32)
    m = trimesh.Trimesh(V, F, process=False)
    assert ply.encode(V, F) == m.export(file_type="ply")
    m.visual.vertex_colors = np.hstack([C, np.full((50, 1), 255, np.uint8)])
    m.vertex_attributes["part"] = part
    assert ply.encode(V, F, C, {"part": part}) == m.export(file_type="ply")
    io.write_ply(tmp_path / "a.ply", V, F, colors=C, vertex_attributes={"part": part})
    v, f, c, a = io.read_mesh(tmp_path / "a.ply")
    assert np.array_equal(v, V.astype(np.float32)) and np.array_equal(f, F) and np.array_equal(c, C)
    assert a.keys() == {"part"} and np.array_equal(a["part"], part)
    # ASCII and a quad: not the layout, read by trimesh (the quad split in two).
    (tmp_path / "q.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"
    )
    assert ply.decode((tmp_path / "q.ply").read_bytes()) is None
    v, f, c, a = io.read_mesh(tmp_path / "q.ply")
    assert v.shape == (4, 3) and f.shape == (2, 3) and c is None

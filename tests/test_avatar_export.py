"""Colour, the skinned glTF and the held-out views, through the real commands on wolf."""

import json
import os
import shutil
import subprocess

import numpy as np
import pytest
from conftest import REPO, WOLF_SPEC, run_cli


@pytest.fixture(scope="module")
def wolf_run(wolf, tmp_path_factory):
    """wolf at 8 views, 128^3, through every command up to avatar.glb; and its held-out views."""
    run = tmp_path_factory.mktemp("run") / "wolf"
    held = run.parent / "wolf_heldout"
    steps = [
        ("reconstruct", wolf, run, "--resolution", "128", "--no-avatar"),
        ("align", run),
        ("render-reference", run),
        ("divide", run),
        ("displace", run),
        ("fit", run),
        ("color", wolf, run),
        ("export", run),
        ("render", WOLF_SPEC, held, "--heldout"),
        ("evaluate", wolf, run, "--heldout", held),
    ]
    for s in steps:
        rc, _, err = run_cli(*s)
        assert rc == 0, (s, err)
    return run, held


def test_colours_match_the_images(wolf_run):
    run, _ = wolf_run
    m = json.loads((run / "metrics.json").read_text())
    # On the subject's pixels (its true silhouette): the colours and the shape together.
    assert m["input_psnr_subject_db"] >= 26.0, m
    assert m["heldout_psnr_subject_db"] >= 22.0, m
    # Over the union of both silhouettes every outline pixel off by one counts as a full error.
    assert m["heldout_psnr_db"] >= 17.0 and m["heldout_silhouette_iou"] >= 0.9, m
    assert m["surface_mean_m"] <= m["aligned_surface_mean_m"]


def test_heldout_views_are_new(wolf_run, wolf):
    _, held = wolf_run
    a = json.loads((wolf / "cameras.json").read_text())["views"]
    b = json.loads((held / "cameras.json").read_text())["views"]
    ca = np.array([-np.array(v["R"]).T @ v["t"] for v in a])
    cb = np.array([-np.array(v["R"]).T @ v["t"] for v in b])
    # Every held-out camera is far from every input camera (half a 45 degree step).
    d = np.linalg.norm(ca[:, None] - cb[None], axis=2)
    assert d.min() > 1.0


def test_glb_loads_and_is_skinned(wolf_run):
    import pygltflib
    import trimesh

    from avatar_steps import export

    run, _ = wolf_run
    glb = run / "avatar.glb"
    gl = pygltflib.GLTF2().load(str(glb))
    names = [gl.nodes[j].name for j in gl.skins[0].joints]
    assert names == export.JOINT_ORDER
    scene = trimesh.load(glb)
    mesh = list(scene.geometry.values())[0]
    ply = trimesh.load(run / "avatar.ply", process=False)
    # The texture's chart seams split vertices: the glb has the avatar's, then their copies.
    seam = gl.meshes[0].primitives[0].extras["seam_vertices"]
    assert len(mesh.vertices) == len(ply.vertices) + len(seam) and 0 < len(seam) < len(ply.vertices)
    assert mesh.visual.material.baseColorTexture.size == (2048, 2048)
    av, ibm, _ = export.read_glb(glb)
    np.testing.assert_allclose(av.vertices, ply.vertices, atol=1e-6)
    np.testing.assert_allclose(av.weights.sum(axis=1), 1.0, atol=1e-5)
    # The bind pose: no rotation leaves every vertex where it is.
    still, _ = export.pose_vertices(av, ibm, {})
    np.testing.assert_allclose(still, av.vertices, atol=1e-5)


def test_turning_the_left_elbow_moves_only_the_left_forearm(wolf_run):
    from scipy.spatial.transform import Rotation

    from avatar_steps import body, export

    run, _ = wolf_run
    av, ibm, _ = export.read_glb(run / "avatar.glb")
    from avatar_steps.io import read_mesh

    _, _, _, attrs = read_mesh(run / "avatar.ply")
    part = attrs["part"].astype(int)
    posed, _ = export.pose_vertices(av, ibm, {"l_elbow": Rotation.from_euler("x", 60, degrees=True).as_matrix()})
    moved = np.linalg.norm(posed - av.vertices, axis=1)
    P = body.PARTS
    assert np.median(moved[part == P.index("l_forearm")]) > 0.05
    assert np.median(moved[part == P.index("l_hand")]) > 0.1
    for still in ("r_forearm", "r_hand", "r_upperarm", "r_thigh", "head", "l_thigh"):
        assert moved[part == P.index(still)].max() < 1e-6, still


def test_animate_command(wolf_run, tmp_path):
    run, _ = wolf_run
    out = tmp_path / "anim.png"
    rc, _, err = run_cli("animate", run / "avatar.glb", out)
    assert rc == 0, err
    import cv2

    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 300
    rc, _, err = run_cli("animate", run / "nothing.glb", tmp_path / "x.png")
    assert rc == 2 and "nothing.glb" in err


VALIDATOR = REPO / ".venv" / "node" / "node_modules" / "gltf-validator"


def validator_report(glb) -> dict:
    """The Khronos glTF Validator's counts on ``glb`` (skips where node or the validator is missing)."""
    if shutil.which("node") is None or not VALIDATOR.is_dir():
        pytest.skip("node or the glTF Validator is missing (make setup installs it where npm is present)")
    out = subprocess.run(
        ["node", str(REPO / "workflow" / "node" / "validate_gltf.js"), str(glb)],
        env={**os.environ, "NODE_PATH": str(VALIDATOR.parent)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_the_khronos_validator_passes_the_avatar(wolf_run):
    """The real client: the Khronos glTF Validator (npm, installed by make setup) on avatar.glb."""
    run, _ = wolf_run
    report = validator_report(run / "avatar.glb")
    assert report["errors"] == 0 and report["warnings"] == 0, report


def test_the_viewers_lighter_glb_is_the_same_avatar(wolf_run, tmp_path):
    """The report viewer's copy of avatar.glb (workflow/scripts/viewer_html.py): the same
    positions and skin, weights within half a step of 1/255, a texture at most 1024 wide; the
    Khronos validator passes it too (KHR_mesh_quantization) with 0 errors and 0 warnings."""
    import importlib.util

    import cv2
    import pygltflib

    from avatar_steps import export

    spec = importlib.util.spec_from_file_location("viewer_html", REPO / "workflow" / "scripts" / "viewer_html.py")
    viewer = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(viewer)
    run, _ = wolf_run
    glb = (run / "avatar.glb").read_bytes()
    light = viewer.viewer_glb(glb)
    assert len(light) < 0.5 * len(glb), (len(light), len(glb))
    (tmp_path / "light.glb").write_bytes(light)
    full, ibm, _ = export.read_glb(run / "avatar.glb")
    gl = pygltflib.GLTF2.load_binary(str(tmp_path / "light.glb"))
    blob = gl.binary_blob()

    def view(i, dtype, width):
        a = gl.accessors[i]
        v = gl.bufferViews[a.bufferView]
        return np.frombuffer(blob[v.byteOffset : v.byteOffset + v.byteLength], dtype).reshape(a.count, width)

    at = gl.meshes[0].primitives[0].attributes
    first = len(full.vertices)  # the atlas's first vertices are the avatar's own, in order
    assert np.array_equal(view(at.POSITION, np.float32, 3)[:first], full.vertices.astype(np.float32))
    w8 = view(at.WEIGHTS_0, np.uint8, 4).astype(int)
    assert (w8.sum(1) == 255).all()
    assert np.abs(w8[:first] / 255 - full.weights).max() <= 1.5 / 255
    j8 = view(at.JOINTS_0, np.uint8, 4)
    assert np.array_equal(j8[:first][w8[:first] > 0], full.joints[w8[:first] > 0])
    image = gl.bufferViews[gl.images[0].bufferView]
    tex = cv2.imdecode(np.frombuffer(blob[image.byteOffset : image.byteOffset + image.byteLength], np.uint8), 1)
    assert gl.images[0].mimeType == "image/jpeg" and tex.shape[:2] == (1024, 1024)
    report = validator_report(tmp_path / "light.glb")
    assert report["errors"] == 0 and report["warnings"] == 0, report

"""The clothed avatar animates: its glTF's skin carries the garments with the limbs under them."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import REPO
from scipy.spatial.transform import Rotation

from avatar_steps import body, export, skirt, synthetic
from avatar_steps.dataset import Dataset
from avatar_steps.pipeline import Options, run_pipeline


@pytest.fixture(scope="module", params=["clothed_jacket", "clothed_dress"])
def avatar(request, tmp_path_factory):
    """(spec name, the glb read back, its inverse bind matrices, the avatar's vertex count, the
    avatar's part of each vertex, the dataset folder, the body's vertex count), 8 views at 128^3."""
    name = request.param
    p = REPO / "datasets_synthetic" / f"{name}.yaml"
    spec = synthetic.parse_spec(yaml.safe_load(p.read_text()), p)
    out = tmp_path_factory.mktemp("clothed") / name
    synthetic.write_dataset(synthetic.render_spec(spec), spec, out, p)
    rec = run_pipeline(Dataset(out), Options(views=8))
    glb = out / "avatar.glb"
    export.write_glb(glb, rec.glb)
    av, ibm, _ = export.read_glb(glb)
    n = len(rec.vertices)
    assert np.allclose(av.vertices[:n], rec.vertices, atol=1e-5)
    return name, av, ibm, n, skirt.layer_parts(np.asarray(rec.aligned.parts), rec.vertices), out, len(rec.aligned.parts)


def _turn(av, ibm, joint, axis, deg):
    return export.pose_vertices(av, ibm, {joint: Rotation.from_euler(axis, deg, degrees=True).as_matrix()})[0]


def test_an_elbow_moves_its_sleeve_and_nothing_across(avatar):
    name, av, ibm, n, parts, _, _ = avatar
    posed = _turn(av, ibm, "l_elbow", "x", -60)[:n]
    moved = np.linalg.norm(posed - av.vertices[:n], axis=1)
    P = list(body.PARTS)
    forearm = np.isin(parts, [P.index("l_forearm"), P.index("l_hand")])
    other = np.isin(parts, [P.index(x) for x in ("r_upperarm", "r_forearm", "r_hand", "r_thigh", "l_thigh", "head")])
    # The forearm (in the jacket: its sleeve, the free-form layer over it) goes with the turn.
    assert np.quantile(moved[forearm], 0.1) > 0.03, (name, np.quantile(moved[forearm], 0.1))
    assert moved[other].max() < 1e-6, (name, moved[other].max())


def test_a_hip_turn_stretches_no_triangle_three_times(avatar):
    """30 degrees at the left hip: no triangle edge longer than 3 times its rest length."""
    name, av, ibm, n, _, _, _ = avatar
    posed = _turn(av, ibm, "l_hip", "x", -30)
    F = av.faces
    rest = np.linalg.norm(av.vertices[F] - av.vertices[np.roll(F, 1, axis=1)], axis=2)
    now = np.linalg.norm(posed[F] - posed[np.roll(F, 1, axis=1)], axis=2)
    ratio = now / np.maximum(rest, 1e-9)
    assert ratio.max() <= 3.0, (name, ratio.max())


def test_a_skirt_layer_bridges_the_legs(avatar):
    """Both garments join the legs below the crotch (the dress to mid-shin, the jacket's hem 8 cm
    below it): the avatar carries a skirt layer after the body's vertices. The dress at 8 views,
    128^3: 13.4 mm from its clothed surface without the layer, 3.4 mm with it."""
    from avatar_steps import evaluate, io

    name, av, _, n, _, ds, n_body = avatar
    assert n - n_body >= 8 * skirt.SECTORS  # at least 8 rings (12 cm)
    assert av.faces.max() >= n_body  # its faces are the avatar's
    gv, gf, _, _ = io.read_mesh(ds / "gt" / "mesh.ply")
    m = evaluate.surface_metrics(av.vertices[:n], av.faces, gv, gf)
    assert m["surface_mean_m"] < (0.0045 if name == "clothed_dress" else 0.007), (name, m["surface_mean_m"])


def test_the_khronos_validator_passes_the_skirt_layer(avatar):
    """The layer leaves the hidden body vertices unused: their normals must still be unit ones."""
    from test_avatar_export import validator_report

    *_, ds, _ = avatar
    report = validator_report(ds / "avatar.glb")
    assert report["errors"] == 0 and report["warnings"] == 0, report

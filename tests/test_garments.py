"""Clothes and hair as geometry (avatar_steps.garments): the clothed specs' outer surfaces are
closed, oriented, free of self-intersections, hold the body, stand off it by the garments'
thickness, bridge the legs under skirts and carry the spec's garments as labels; specs without
garments render as before."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from avatar_steps import evaluate, garments, io, population, synthetic
from avatar_steps.errors import InputError

REPO = Path(__file__).resolve().parents[1]
CLOTHED = ["clothed_tshirt", "clothed_jacket", "clothed_skirt", "clothed_dress", "clothed_coat"]

# sha256 over "path sha256" lines of every file of the folder, rendered on the project's 2-core
# reference machine (Mesa llvmpipe): wolf by the code before garments existed (a33d2b8), the
# population's member 2 (unclothed) since the population's draws were widened.
UNCLOTHED_DIGESTS = {
    ("wolf", None): "4b81a9ae04a46b70a923c82fb3e1525e2fb694c774e5008995cdb701293948b4",
    ("population", 2): "ede53f7173dc4c3204754f6e586529ce4c28d1fa4e0439f8518bfc5fecd590ba",
}


def folder_digest(folder: Path, raster: bool = True) -> str:
    """One digest of a folder's files, byte for byte; without ``raster``, of the files the
    rasteriser does not make (the images and masks change in their last bits with the machine's
    Mesa), their numbers rounded to the nanometre (the body model's arithmetic may move a
    vertex by a unit in the last place)."""
    lines = (
        f"{p.relative_to(folder).as_posix()} {hashlib.sha256(_content(p, rounded=not raster)).hexdigest()}\n"
        for p in sorted(folder.rglob("*"))
        if p.is_file() and (raster or p.suffix not in (".png", ".jpg"))
    )
    return hashlib.sha256("".join(lines).encode()).hexdigest()


def _content(p: Path, rounded: bool) -> bytes:
    if rounded and p.suffix == ".ply":
        m = trimesh.load(p, process=False)
        parts = [np.round(m.vertices, 9) + 0.0, np.asarray(m.faces)]  # + 0.0: no negative zeros
        colors = getattr(m.visual, "vertex_colors", None)
        return b"".join(np.ascontiguousarray(a).tobytes() for a in parts + ([colors] if colors is not None else []))
    if rounded and p.suffix == ".json":
        return json.dumps(_rounded(json.loads(p.read_text())), sort_keys=True).encode()
    return p.read_bytes()


def _rounded(x):
    if isinstance(x, float):
        return round(x, 9) + 0.0
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    return x


def render(name: str, out: Path, member=None):
    rel = f"datasets_synthetic/{name}.yaml"
    data = io.read_yaml(REPO / rel)
    if member is not None:
        data = population.population_member(data, member, rel)
    spec = synthetic.parse_spec(data, rel)
    t = time.perf_counter()
    ds = synthetic.render_spec(spec)
    synthetic.write_dataset(ds, spec, out, rel)
    return spec, ds, time.perf_counter() - t


@pytest.fixture(scope="module")
def clothed(tmp_path_factory):
    """Each clothed spec rendered: name -> (spec, dataset folder, clothed mesh, body mesh, seconds)."""
    root = tmp_path_factory.mktemp("clothed")
    out = {}
    for name in CLOTHED:
        spec, _, seconds = render(name, root / name)
        mesh = trimesh.load(root / name / "gt" / "mesh.ply", process=False)
        body = trimesh.load(root / name / "gt" / "body.ply", process=False)
        out[name] = (spec, root / name, mesh, body, seconds)
    return out


def crossing_pairs(V: np.ndarray, F: np.ndarray) -> int:
    """The number of pairs of triangles sharing no vertex where an edge of one passes through
    the inside of the other (margins of 1e-6 in the edge's and the triangle's coordinates:
    touching is not crossing). Candidates: triangles whose boxes overlap, found by hashing each
    box's corner on a grid of the largest box's size."""
    tri = V[F]
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    s = float((hi - lo).max()) * 1.001
    key = np.floor((lo - lo.min(axis=0)) / s).astype(np.int64) + 1
    K = key.max(axis=0) + 2
    code = (key[:, 0] * K[1] + key[:, 1]) * K[2] + key[:, 2]
    order = np.argsort(code, kind="stable")
    codes = code[order]
    offsets = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) >= (0, 0, 0)]
    found = 0
    for a, b, c in offsets:
        target = code + (a * K[1] + b) * K[2] + c
        start, end = np.searchsorted(codes, target), np.searchsorted(codes, target, side="right")
        n = end - start
        i = np.repeat(np.arange(len(F)), n)
        j = order[np.repeat(start, n) + np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)]
        keep = (i < j) if (a, b, c) == (0, 0, 0) else np.ones(len(i), bool)
        keep &= np.all((lo[i] <= hi[j]) & (lo[j] <= hi[i]), axis=1)
        keep &= ~(F[i][:, :, None] == F[j][:, None, :]).any(axis=(1, 2))
        i, j = i[keep], j[keep]
        hit = np.zeros(len(i), bool)
        for p, q in ((i, j), (j, i)):
            for e in range(3):
                hit |= _segment_crosses(tri[p, e], tri[p, (e + 1) % 3], tri[q])
        found += int(hit.sum())
    return found


def _segment_crosses(p0, p1, t, eps=1e-6):
    """Moeller-Trumbore, vectorised: the segment p0-p1 passes through the inside of triangle t."""
    d = p1 - p0
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    h = np.cross(d, e2)
    det = (e1 * h).sum(axis=1)
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = p0 - t[:, 0]
    u = inv * (s * h).sum(axis=1)
    qv = np.cross(s, e1)
    v = inv * (d * qv).sum(axis=1)
    w = inv * (e2 * qv).sum(axis=1)
    return ok & (u > eps) & (v > eps) & (u + v < 1 - eps) & (w > eps) & (w < 1 - eps)


def test_crossing_pairs_finds_crossings():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.2, 0.3, 0.5]], float)
    assert crossing_pairs(V, np.array([[0, 1, 2], [3, 4, 5]])) == 1
    V[3:, 2] += 1.0  # lifted clear
    assert crossing_pairs(V, np.array([[0, 1, 2], [3, 4, 5]])) == 0
    a, b = trimesh.creation.icosphere(3, radius=0.1), trimesh.creation.icosphere(3, radius=0.1)
    assert crossing_pairs(np.asarray(a.vertices), np.asarray(a.faces)) == 0
    b.apply_transform(trimesh.transformations.rotation_matrix(0.3, [1, 2, 3]))
    b.apply_translation([0.05, 0.01, 0.003])  # two spheres overlapping: crossing along a circle
    both = trimesh.util.concatenate([a, b])
    assert crossing_pairs(np.asarray(both.vertices), np.asarray(both.faces)) > 50


@pytest.mark.parametrize("name", CLOTHED)
def test_closed_oriented_and_free_of_self_intersections(clothed, name):
    _, _, mesh, _, _ = clothed[name]
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.is_volume and mesh.volume > 0  # outward
    assert crossing_pairs(np.asarray(mesh.vertices), np.asarray(mesh.faces)) == 0


@pytest.mark.parametrize("name", CLOTHED)
def test_the_body_is_inside(clothed, name):
    import open3d as o3d

    _, _, mesh, body, _ = clothed[name]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    sd = scene.compute_signed_distance(o3d.core.Tensor(np.asarray(body.vertices, np.float32))).numpy()
    assert np.mean(sd <= 0.001) >= 0.995, np.percentile(sd, [50, 99, 100])  # inside or within 1 mm
    assert sd.max() < 0.004


@pytest.mark.parametrize("name", CLOTHED)
def test_garments_stand_off_by_their_thickness(clothed, name):
    spec, folder, mesh, body, _ = clothed[name]
    parts = io.read_json(folder / "gt" / "parts.json")
    V, lab = np.asarray(mesh.vertices), np.asarray(parts["vertex_garment"])
    d = evaluate.distance_to(np.asarray(body.vertices), np.asarray(body.faces), V)
    checked = 0
    for g in spec.garments:
        # Shirts, jackets, coats and plain trousers: a band of one thickness (the bridging
        # below a jacket's hem and flares are further off, the median stays on the band).
        if g["kind"] in ("shirt", "jacket") or (g["kind"] == "trousers" and not g["flare_m"]):
            sel = lab == parts["garments"].index(g["kind"])
            med = float(np.median(d[sel]))
            assert abs(med - g["thickness_m"]) <= 0.3 * g["thickness_m"], (g["kind"], med, g["thickness_m"])
            checked += 1
    skin = lab == 0
    assert np.median(d[skin]) < 0.0015  # uncovered skin is the body's own surface
    assert checked or name == "clothed_dress"


@pytest.mark.parametrize("name", ["clothed_skirt", "clothed_dress", "clothed_coat"])
def test_skirts_bridge_the_legs(clothed, name):
    from avatar_steps import body as body_mod

    spec, folder, mesh, body, _ = clothed[name]
    joints = {k: np.asarray(v) for k, v in io.read_json(folder / "gt" / "joints.json")["joints"].items()}
    V = np.asarray(body.vertices)
    lv = garments.body_levels(body_mod.Body(V, np.asarray(body.faces), body_mod.rig().parts, joints, None))
    lift = V[:, 1].min()  # the shoes' soles stand on the floor, the body above them
    g = next(g for g in spec.garments if g["kind"] in ("skirt", "dress", "jacket"))
    hem = g["hem_height_m"] + lift if "hem_height_m" in g else lv["crotch"] - g["hem_m"]
    y = hem + 0.3 * (lv["crotch"] - hem)  # below the crotch, above the hem
    for m, blobs in ((body, 2), (mesh, 1)):  # two legs apart; one skirt around them
        assert slice_blobs(m, y) == blobs, (name, y)


def slice_blobs(mesh, y: float, step: float = 0.002) -> int:
    """The connected pieces of a closed mesh's horizontal section at height y (sampled on a grid)."""
    import open3d as o3d
    from scipy import ndimage

    lo, hi = mesh.bounds[0] - step, mesh.bounds[1] + step
    X, Z = np.meshgrid(np.arange(lo[0], hi[0], step), np.arange(lo[2], hi[2], step), indexing="ij")
    P = np.stack([X, np.full_like(X, y), Z], axis=-1).reshape(-1, 3).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    inside = scene.compute_occupancy(o3d.core.Tensor(P)).numpy().reshape(X.shape) > 0.5
    return int(ndimage.label(inside)[1])


@pytest.mark.parametrize("name", CLOTHED)
def test_labels_name_the_garments(clothed, name):
    spec, folder, mesh, _, _ = clothed[name]
    parts = io.read_json(folder / "gt" / "parts.json")
    kinds = [g["kind"] for g in spec.garments]
    assert parts["garments"] == ["skin"] + kinds
    assert len(parts["vertex_garment"]) == len(parts["labels"]) == len(mesh.vertices)
    used = {parts["garments"][i] for i in set(parts["vertex_garment"])}
    assert used == {"skin"} | set(kinds), used
    assert parts["parts"] == list(synthetic.body_mod.PARTS)


def test_determinism(clothed, tmp_path):
    # No bound on the render's time here (20.8 s once for the jacket on a loaded machine): a timed
    # test fails with the machine's load, not with the code.
    spec, folder, *_ = clothed["clothed_tshirt"]
    render("clothed_tshirt", tmp_path / "again")
    assert folder_digest(tmp_path / "again") == folder_digest(folder)


@pytest.mark.parametrize("name, member", list(UNCLOTHED_DIGESTS))
def test_unclothed_specs_render_as_before(tmp_path, name, member):
    _, ds, _ = render(name, tmp_path / "out", member)
    assert ds.clothed is None and not (tmp_path / "out" / "gt" / "body.ply").exists()
    assert folder_digest(tmp_path / "out", raster=False) == UNCLOTHED_DIGESTS[name, member]


def test_population_outfits_leave_the_unclothed_members_as_they_were():
    data = yaml.safe_load((REPO / "datasets_synthetic" / "population.yaml").read_text())
    bare = json.loads(json.dumps(data))
    del bare["population"]["outfits"]
    clothed = 0
    for m in range(40):
        a, b = population.population_member(data, m, "p"), population.population_member(bare, m, "p")
        if "garments" in a["subject"]:
            clothed += 1
            spec = synthetic.parse_spec(a, "p")  # the drawn garments are a valid spec
            assert spec.garments and a["subject"]["shape"] == b["subject"]["shape"]
        else:
            assert a == b
    assert 10 <= clothed <= 30


@pytest.mark.parametrize(
    "garment, field",
    [
        ({"kind": "cape"}, "subject.garments[0].kind"),
        ({"kind": "skirt", "sleeves": "long"}, "subject.garments[0].sleeves"),
        ({"kind": "jacket", "thickness_m": 0.5}, "subject.garments[0].thickness_m"),
        ({"kind": "hair", "bun": {}}, "subject.garments[0].bun"),
    ],
)
def test_bad_garments_are_refused(wolf_spec_dict, garment, field):
    d = json.loads(json.dumps(wolf_spec_dict))
    d["subject"]["garments"] = [garment]
    with pytest.raises(InputError) as e:
        synthetic.parse_spec(d, "w.yaml")
    assert field in str(e.value), str(e.value)


def test_one_garment_per_kind(wolf_spec_dict):
    d = json.loads(json.dumps(wolf_spec_dict))
    d["subject"]["garments"] = [{"kind": "shoes"}, {"kind": "shoes"}]
    with pytest.raises(InputError, match=r"subject.garments\[1\].kind"):
        synthetic.parse_spec(d, "w.yaml")

"""The on-disk cache (body model arrays, the decimated reference) and the fit's exact derivatives."""

import os
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from avatar_steps import body, cache

REPO = Path(__file__).resolve().parents[1]


def _store(args):
    root, digest = args
    os.environ["AVATAR_STEPS_CACHE"] = root
    return cache.store("t", digest, {"a": np.arange(100_000, dtype=np.float64), "b": np.eye(3)})


def test_store_is_atomic_and_safe_under_concurrent_writers(tmp_path, monkeypatch):
    monkeypatch.setenv("AVATAR_STEPS_CACHE", str(tmp_path))
    assert cache.cache_dir() == tmp_path
    assert cache.load("t", "k1") is None
    with ProcessPoolExecutor(4) as ex:
        assert all(ex.map(_store, [(str(tmp_path), "k1")] * 8))
    entries = sorted(p.name for p in tmp_path.iterdir())
    assert entries == ["t-k1"]  # one entry, no temporary folder left behind
    got = cache.load("t", "k1")
    assert isinstance(got["a"], np.memmap) and np.array_equal(got["a"], np.arange(100_000))
    assert np.array_equal(got["b"], np.eye(3))
    # A folder without its completion mark (a writer killed half-way) is not read.
    (tmp_path / "t-k2").mkdir()
    np.save(tmp_path / "t-k2" / "a.npy", np.zeros(3))
    assert cache.load("t", "k2") is None
    assert cache.key("x", 1) != cache.key("x", 2) and cache.key("x", 1) == cache.key("x", 1)


def test_an_unwritable_cache_is_skipped(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("AVATAR_STEPS_CACHE", str(blocker / "cache"))
    assert cache.store("t", "k", {"a": np.zeros(2)}) is False
    assert cache.load("t", "k") is None
    monkeypatch.delenv("AVATAR_STEPS_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "avatar_steps"


def test_cached_model_arrays_equal_the_librarys(tmp_path, monkeypatch):
    from body_models.anny import _io

    monkeypatch.setenv("AVATAR_STEPS_CACHE", str(tmp_path))
    path = body.anny_model_path()
    want = _io.load_model_data_numpy(path)
    built = cache.anny_assets(path)  # made from the library's loader, then stored
    mapped = cache.anny_assets(path)  # read back, memory-mapped
    assert isinstance(mapped.blendshapes, np.memmap)
    for got in (built, mapped):
        for name in ("template_vertices", "blendshapes", "lbs_weights", "bone_rolls_rotmat", "faces", "triangles"):
            a, b = getattr(got, name), getattr(want, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        assert got.bone_labels == want.bone_labels
        assert got.kinematic_tree.parents == want.kinematic_tree.parents
        assert np.array_equal(got.compact_skinning.joint_weights, want.compact_skinning.joint_weights)


def test_reference_cache_gives_the_same_reference_without_open3d(tmp_path):
    code = (
        "import sys, numpy as np\n"
        "from avatar_steps import reference\n"
        "r = reference.make_reference(None, 3000)\n"
        "np.savez(sys.argv[1], v=r.vertices, f=r.faces, p=r.parts, mf=r.map_faces, mb=r.map_bary)\n"
        "print('open3d' in sys.modules)\n"
    )
    env = {**os.environ, "AVATAR_STEPS_CACHE": str(tmp_path / "cache")}
    outs = []
    for i in range(2):
        p = subprocess.run(
            [sys.executable, "-c", code, str(tmp_path / f"r{i}.npz")], env=env, cwd=REPO, capture_output=True, text=True
        )
        assert p.returncode == 0, p.stderr
        outs.append(p.stdout.strip())
    assert outs == ["True", "False"]  # decimated once, then read back
    a, b = np.load(tmp_path / "r0.npz"), np.load(tmp_path / "r1.npz")
    for k in a.files:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k
    assert len(a["f"]) == 3000


def test_the_body_model_loads_without_the_download_stack():
    """body-models is imported without huggingface_hub (its downloads are never made here), and
    a later import of huggingface_hub still gets the real library."""
    code = (
        "import sys\n"
        "from avatar_steps import body\n"
        "body.model()\n"
        "print('huggingface_hub' in sys.modules)\n"
        "import huggingface_hub\n"
        "print(hasattr(huggingface_hub, 'HfApi'))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["False", "True"]


@pytest.fixture(scope="module")
def skinned():
    from avatar_steps import fit
    from avatar_steps.skinning import SkinnedPoints

    m = body.model()
    idx = fit.sample_vertices(np.asarray(m._assets.template_vertices), 0.06)
    names = list(m.joint_names)
    rows = {j: r for r, j in enumerate(m.pose_joint_indices["body_pose"])}
    bones = [names.index(b) for b in fit.FIT_BONES]
    return SkinnedPoints(idx, bones, [rows[j] for j in bones]), idx


def test_skinning_derivatives_match_finite_differences(skinned):
    """The exact derivatives against central differences of the body model itself (body.forward)."""
    sp, idx = skinned
    m = body.model()
    rng = np.random.default_rng(3)
    shape = np.array([0.42, 0.45, 0.6, 0.38, 0.55, 0.44])  # away from the blend's anchors (kinks)
    pose = np.asarray(m.get_rest_pose(batch_dims=(1,))["body_pose"][0], float) + rng.normal(0, 0.2, (64, 3))

    def verts(s, p):
        q = m.get_rest_pose(batch_dims=(1,))
        q["shape"], q["body_pose"] = s[None], p[None]
        return body.forward(q, vertex_indices=idx)[0]

    v, dshape, dpose = sp.forward(shape, pose, derivatives=True)
    assert np.abs(v - verts(shape, pose)).max() < 1e-9
    for k in range(6):  # float32 targets, and the coefficients differenced one-sided: a wider bound
        e = np.eye(6)[k] * 1e-3
        num = (verts(shape + e, pose) - verts(shape - e, pose)) / 2e-3
        assert np.abs(num - dshape[:, :, k]).max() < 2e-3 * max(np.abs(num).max(), 1e-3), k
    for b, row in enumerate(sp.rows):
        for c in range(3):
            p1, p2 = pose.copy(), pose.copy()
            p1[row, c] += 1e-6
            p2[row, c] -= 1e-6
            num = (verts(shape, p1) - verts(shape, p2)) / 2e-6
            assert np.abs(num - dpose[:, :, 3 * b + c]).max() < 1e-6, (b, c)
    assert np.abs(dpose).max() > 0.1  # the limbs do move

"""Hostile input files: each ends with exit status 2 and one line naming the file and the field,
never a traceback, with bounded time and memory, and leaves the input folder as it was.

The cases of tests/test_bad_inputs.py are not repeated here: these are the files a hostile
tester made (deep nesting, bombs, other encodings, misspelt keys, implausible cameras, a full
disk), each on a copy of the wolf dataset with one defect."""

import hashlib
import json
import os
import shutil
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
import test_bad_inputs
import yaml
from conftest import REPO, run_cli
from test_bad_inputs import _cam_edit, _meta, _one_line

from avatar_steps import io
from avatar_steps.dataset import Dataset, check_ground_truth, dataset_cameras, view_stubs
from avatar_steps.errors import InputError

damaged = test_bad_inputs.damaged  # a fresh copy of the wolf dataset, to damage


def _digest(folder: Path) -> dict:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _png(w: int, h: int, rows: int = 500) -> bytes:
    """A grey PNG of w x h black pixels whose compressed stream is small (a decompression bomb
    for large w, h): the same deflate block, fully flushed, repeated; its checksums right."""

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    rows = min(rows, h)
    block = bytes((w + 1) * rows)  # each row: filter byte 0, then w black pixels
    c = zlib.compressobj(9)
    first = c.compress(block) + c.flush(zlib.Z_FULL_FLUSH)
    again = c.compress(block) + c.flush(zlib.Z_FULL_FLUSH)
    end = c.flush()[:-4]
    check = 1
    for _ in range(h // rows):
        check = zlib.adler32(block, check)
    idat = first + again * (h // rows - 1) + end + struct.pack(">I", check)
    head = chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
    return b"\x89PNG\r\n\x1a\n" + head + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def _write(rel: str, data):
    def damage(d):
        p = d / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        (p.write_bytes if isinstance(data, bytes) else p.write_text)(data)

    return damage


def _yaml_edit(fn):
    def damage(d):
        m = yaml.safe_load((d / "dataset.yaml").read_text())
        fn(m)
        (d / "dataset.yaml").write_text(yaml.safe_dump(m))

    return damage


def _latin1(rel: str):
    def damage(d):
        p = d / rel
        p.write_bytes(p.read_bytes().replace(b'"view_03"', b'"vi\xe9w_03"').replace(b"notes: ", b"notes: caf\xe9 "))

    return damage


def _truncate(rel: str, keep: float = 0.5):
    def damage(d):
        b = (d / rel).read_bytes()
        (d / rel).write_bytes(b[: int(len(b) * keep)])

    return damage


def _flip_idat_byte(rel: str):
    def damage(d):
        b = bytearray((d / rel).read_bytes())
        b[b.index(b"IDAT") + 200] ^= 0xFF
        (d / rel).write_bytes(bytes(b))

    return damage


def _jpeg_truncated(vid: str):
    def damage(d):
        import cv2

        img = cv2.imread(str(d / "images" / f"{vid}.png"))
        ok, buf = cv2.imencode(".jpg", img)
        (d / "images" / f"{vid}.png").unlink()
        (d / "images" / f"{vid}.jpg").write_bytes(buf.tobytes()[: len(buf) * 2 // 3])

    return damage


def _turntable(extra=None):
    def damage(d):
        (d / "cameras.json").unlink()
        block = {"distance_m": 3.2, "camera_height_m": 1.0, "subject_height_m": 1.7, "angles_deg": [0] * 8}
        _meta(d, turntable={**block, **(extra or {})})

    return damage


def _with_key_twice(d):
    text = (d / "cameras.json").read_text()
    (d / "cameras.json").write_text(text.replace('"width":', '"height": 512, "width":', 1))


def _huge_number(d):
    text = (d / "cameras.json").read_text()
    (d / "cameras.json").write_text(text.replace('"width": 256', '"width": 2' + "0" * 5000, 1))


def _yaml_bomb(d):
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    text = (d / "dataset.yaml").read_text()
    (d / "dataset.yaml").write_text(text + "bomb:\n" + "".join(f"  {line}\n" for line in lines))


DEEP = 100_000
# (id, the one defect, the substrings the one line must hold); the command is `segment DS OUT`.
DATASET_CASES = [
    (
        "cameras.json nested 100000 deep",
        _write("cameras.json", '{"views": ' + "[" * DEEP + "]" * DEEP + "}"),
        ["cameras.json", "line 1", "at most 32 nested levels"],
    ),
    (
        "dataset.yaml nested 100000 deep",
        lambda d: (d / "dataset.yaml").write_text(
            (d / "dataset.yaml").read_text() + "deep: " + "[" * DEEP + "]" * DEEP
        ),
        ["dataset.yaml", "line", "at most 32 nested levels"],
    ),
    ("dataset.yaml an alias bomb", _yaml_bomb, ["dataset.yaml", "line", "aliases expanded"]),
    (
        "dataset.yaml an alias inside itself",
        lambda d: (d / "dataset.yaml").write_text((d / "dataset.yaml").read_text() + "loop: &a [1, *a]\n"),
        ["dataset.yaml", "line", "alias inside its own anchor"],
    ),
    (
        "cameras.json over 16 MiB",
        lambda d: (d / "cameras.json").write_text((d / "cameras.json").read_text() + " " * (17 * 2**20)),
        ["cameras.json", "(file)", "at most 16.0 MiB (found 17.0 MiB)"],
    ),
    ("dataset.yaml over 1 MiB", lambda d: _meta(d, notes="x" * 2**21), ["dataset.yaml", "(file)", "at most 1.0 MiB"]),
    ("dataset.yaml in Latin-1", _latin1("dataset.yaml"), ["dataset.yaml", "(file)", "UTF-8 text (byte 0xe9 on line"]),
    ("cameras.json in Latin-1", _latin1("cameras.json"), ["cameras.json", "(file)", "UTF-8 text (byte 0xe9 on line"]),
    (
        "a view id ending in a newline",
        _yaml_edit(lambda m: m["views"].__setitem__(2, "view_02\n")),
        ["dataset.yaml", "views[2]", "letters, digits"],
    ),
    (
        "a camera id ending in a newline",
        _cam_edit(lambda v: v[4].__setitem__("id", "view_04\n")),
        ["cameras.json", "views[4].id", "letters, digits"],
    ),
    (
        "dataset.yaml: turntabel",
        _yaml_edit(lambda m: m.__setitem__("turntabel", {"distance_m": 3})),
        ["dataset.yaml", "turntabel: unknown field", "did you mean 'turntable'"],
    ),
    (
        "cameras.json: an unknown camera field",
        _cam_edit(lambda v: v[2].__setitem__("focal", 620)),
        ["cameras.json", "views[2].focal: unknown field"],
    ),
    (
        "dataset.yaml: an unknown turntable field",
        _turntable({"focal_mm": 35}),
        ["dataset.yaml", "turntable.focal_mm: unknown field"],
    ),
    ("cameras.json: a key given twice", _with_key_twice, ["cameras.json", "(file)", "'height' is given twice"]),
    (
        "dataset.yaml: a key given twice",
        lambda d: (d / "dataset.yaml").write_text((d / "dataset.yaml").read_text() + "name: other\n"),
        ["dataset.yaml", "line", "'name' is given twice"],
    ),
    (
        "dataset.yaml: a key that is not text",
        _turntable({7: 1}),
        ["dataset.yaml", "turntable", "text keys (found the key 7)"],
    ),
    (
        "dataset.yaml: NaN in the turntable",
        lambda d: (
            (d / "cameras.json").unlink()
            or (d / "dataset.yaml").write_text(
                (d / "dataset.yaml").read_text()
                + "turntable: {distance_m: .nan, camera_height_m: 1, subject_height_m: 1.7, angles_deg: [0]}\n"
            )
        ),
        ["dataset.yaml", "turntable.distance_m", "a finite number"],
    ),
    (
        "a focal length of 1e-9 px",
        _cam_edit(lambda v: v[0]["K"][0].__setitem__(0, 1e-9)),
        ["cameras.json", "views[0].K", "focal lengths from 0.512 to 512000 px", "found 1e-09"],
    ),
    (
        "a principal point a million pixels away",
        _cam_edit(lambda v: v[1]["K"][1].__setitem__(2, 1e6)),
        ["cameras.json", "views[1].K", "principal point"],
    ),
    ("a number of 5000 digits", _huge_number, ["cameras.json", "(file)", "valid JSON"]),
    (
        "a PNG of 20000x20000 pixels (a decompression bomb)",
        _write("images/view_00.png", _png(20000, 20000)),
        ["images/view_00.png", "image", "at most 64 megapixels (its header says 20000x20000)"],
    ),
    ("a truncated PNG", _truncate("images/view_02.png"), ["images/view_02.png", "image", "decodable"]),
    (
        "a PNG with a corrupt byte",
        _flip_idat_byte("backgrounds/view_05.png"),
        ["backgrounds/view_05.png", "background", "decodable"],
    ),
    ("a truncated JPEG", _jpeg_truncated("view_03"), ["images/view_03.jpg", "image", "a whole JPEG"]),
]


@pytest.mark.parametrize("name,damage,needles", DATASET_CASES, ids=[c[0] for c in DATASET_CASES])
def test_hostile_dataset(name, damage, needles, damaged, tmp_path):
    damage(damaged)
    before = _digest(damaged)
    out = tmp_path / "out"
    t = time.perf_counter()
    rc, _, err = run_cli("segment", damaged, out)
    assert time.perf_counter() - t < 20, "a refusal takes no real work"
    _one_line(rc, err, needles)
    assert not out.exists()
    assert _digest(damaged) == before


def test_a_decompression_bomb_is_refused_from_its_header(damaged, tmp_path):
    """20000x20000 pixels in 389 KB: refused from the header within 300 MB (decoding it would take
    400 MB of pixels and seconds)."""
    (damaged / "images" / "view_00.png").write_bytes(_png(20000, 20000))
    assert (damaged / "images" / "view_00.png").stat().st_size < 500_000
    probe = (
        "import resource, subprocess, sys, time\n"
        "t = time.perf_counter()\n"
        f"p = subprocess.run([sys.executable, '-m', 'avatar_steps', 'segment', {str(damaged)!r}, "
        f"{str(tmp_path / 'out')!r}], capture_output=True, text=True, cwd={str(REPO)!r})\n"
        "wall = time.perf_counter() - t\n"
        "rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024\n"
        "print(p.returncode, wall, rss); sys.stderr.write(p.stderr)\n"
    )
    p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    rc, wall, rss = p.stdout.split()
    _one_line(int(rc), p.stderr, ["view_00.png", "megapixels"])
    # Refused from the header: decoding would take 400 MB of pixels. The wall time is not
    # asserted: it follows the machine's load (2.8 s once under four other processes).
    assert int(rss) < 300 * 2**20, f"{int(rss) / 2**20:.0f} MB in {float(wall):.1f} s"


def test_a_population_spec_with_an_unknown_range(tmp_path):
    spec = yaml.safe_load((REPO / "datasets_synthetic" / "population.yaml").read_text())
    spec["population"]["ranges"]["shap"] = spec["population"]["ranges"].pop("shape")
    p = tmp_path / "in" / "pop.yaml"
    p.parent.mkdir()
    p.write_text(yaml.safe_dump(spec))
    before = _digest(p.parent)
    rc, _, err = run_cli("render", p, tmp_path / "out", "--member", "0")
    _one_line(rc, err, ["pop.yaml", "population.ranges.shap: unknown field", "did you mean 'shape'"])
    assert not (tmp_path / "out").exists() and _digest(p.parent) == before


@pytest.fixture
def config(tmp_path):
    def write(edit):
        cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
        edit(cfg)
        p = tmp_path / "in" / "c.yaml"
        p.parent.mkdir(exist_ok=True)
        p.write_text(yaml.safe_dump(cfg))
        return p

    return write


def test_a_config_with_two_datasets_of_one_name(config):
    p = config(lambda c: c["datasets"].append(dict(c["datasets"][0], views=[4])))
    before = _digest(p.parent)
    rc, _, err = run_cli("validate-config", p)
    name = yaml.safe_load(p.read_text())["datasets"][0]["name"]
    n = len(yaml.safe_load(p.read_text())["datasets"]) - 1
    _one_line(rc, err, ["c.yaml", f"datasets[{n}].name", f"unique dataset names ('{name}' is datasets[0] too)"])
    assert _digest(p.parent) == before


def test_the_workflow_refuses_two_datasets_of_one_name(config):
    p = config(lambda c: c["datasets"].append(dict(c["datasets"][0])))
    snakemake = str(Path(sys.executable).with_name("snakemake"))
    q = subprocess.run([snakemake, "-n", "--configfile", str(p)], capture_output=True, text=True, cwd=REPO)
    _one_line(q.returncode, q.stderr, ["c.yaml", ".name", "unique dataset names"])


def test_a_config_nested_too_deep(config):
    p = config(lambda c: c.__setitem__("results", "x"))
    p.write_text(p.read_text() + "deep: " + "[" * 40 + "]" * 40 + "\n")
    rc, _, err = run_cli("validate-config", p)
    _one_line(rc, err, ["c.yaml", "line", "at most 32 nested levels"])


def _npz_claiming(path: Path, shape, dtype="|u1", data=b"\0" * 64, **arrays):
    """An .npz whose occupancy header claims ``shape`` over a few bytes of data."""
    import zipfile

    header = f"{{'descr': '{dtype}', 'fortran_order': False, 'shape': {tuple(shape)!r}, }}"
    header = header.ljust(117) + "\n"  # 10 + 118 bytes: a multiple of 64
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("occupancy.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + data)
        for name, a in arrays.items():
            with z.open(f"{name}.npy", "w") as f:
                np.lib.format.write_array(f, np.asarray(a))


@pytest.mark.parametrize(
    "shape,dtype,needles",
    [((5000, 5000, 5000), "|u1", ["occupancy", "at most"]), ((4, 4, 4), "|O", ["occupancy", "array of numbers"])],
    ids=["hull.npz claiming 125 GB", "hull.npz of Python objects"],
)
def test_a_hostile_hull(shape, dtype, needles, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    _npz_claiming(run / "hull.npz", shape, dtype, origin=np.zeros(3), voxel_size=np.float64(0.1))
    before = _digest(run)
    rc, _, err = run_cli("slices", run)
    _one_line(rc, err, ["hull.npz", *needles])
    assert _digest(run) == before


def test_a_mesh_with_faces_out_of_range(wolf, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    io.write_ply(run / "aligned.ply", V, np.array([[0, 1, 99]]), vertex_attributes={"part": np.zeros(3, np.int32)})
    shutil.copy(wolf / "cameras.json", run / "cameras.json")
    before = _digest(run)
    rc, _, err = run_cli("render-reference", run)
    _one_line(rc, err, ["aligned.ply", "faces", "vertex indices from 0 to 2"])
    assert _digest(run) == before


# ---------------------------------------------------------------- a full disk
@pytest.fixture
def small_disk(tmp_path):
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a 1 MiB tmpfs needs root")
    p = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if p.returncode != 0:
        pytest.skip(f"this machine cannot mount a tmpfs: {p.stderr.strip()}")
    yield mnt
    subprocess.run(["umount", str(mnt)], check=False)


def _fill(disk: Path) -> None:
    fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        for size in (2**16, 2**12, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError:
                pass
    finally:
        os.close(fd)


def test_segment_into_a_full_disk(wolf, small_disk):
    """Silhouettes into a full disk: one line naming the mask, and the old masks left whole."""
    out = small_disk / "seg"
    rc, _, err = run_cli("segment", wolf, out)
    assert rc == 0, err
    before, inputs = _digest(out), _digest(wolf)
    _fill(small_disk)
    rc, _, err = run_cli("segment", wolf, out)
    _one_line(rc, err, [str(out / "masks"), "(write): a ", "written in full (disk full or not writable?"])
    assert _digest(out) == before, "the old masks and segment.json are left as they were"
    leftovers = [p for p in small_disk.rglob("*") if p.name.startswith(".") or (p.is_file() and not p.stat().st_size)]
    assert not leftovers, leftovers
    assert _digest(wolf) == inputs


def test_a_json_into_a_full_disk(small_disk):
    (small_disk / "a.json").write_text('{"old": true}\n')
    _fill(small_disk)
    with pytest.raises(InputError) as e:
        io.write_json(small_disk / "a.json", {"values": list(range(10000))})
    assert str(e.value).startswith(f"{small_disk / 'a.json'}: (write): a ") and "\n" not in str(e.value)
    assert (small_disk / "a.json").read_text() == '{"old": true}\n'
    assert sorted(p.name for p in small_disk.iterdir()) == ["a.json", "filler"]


# ---------------------------------------------------------------- the ground truth, up front
def _gt_cases():
    def mesh_without_faces(d):
        io.write_ply(d / "gt" / "mesh.ply", np.random.default_rng(0).random((10, 3)))

    def joints_short(d):
        j = json.loads((d / "gt" / "joints.json").read_text())
        j["joints"]["l_knee"] = [0.1, 0.5]
        (d / "gt" / "joints.json").write_text(json.dumps(j))

    return [
        ("gt mesh truncated", _truncate("gt/mesh.ply"), ["gt/mesh.ply", "ground truth", "readable PLY"]),
        ("gt mesh without faces", mesh_without_faces, ["gt/mesh.ply", "ground truth", "faces"]),
        ("gt joints a list", _write("gt/joints.json", '{"joints": [1, 2]}'), ["gt/joints.json", "joints"]),
        ("gt joint of two numbers", joints_short, ["gt/joints.json", "joints.l_knee", "3 finite numbers"]),
        ("gt cameras truncated", _truncate("gt/cameras.json"), ["gt/cameras.json", "valid JSON"]),
        ("gt mask truncated", _truncate("gt/masks/view_01.png"), ["gt/masks/view_01.png", "ground truth mask"]),
        (
            "gt mask of another size",
            lambda d: shutil.copy(REPO / "tests" / "data" / "small.png", d / "gt" / "masks" / "view_06.png"),
            ["gt/masks/view_06.png", "size 256x512"],
        ),
    ]


@pytest.mark.parametrize("name,damage,needles", _gt_cases(), ids=[c[0] for c in _gt_cases()])
def test_broken_ground_truth_is_found_up_front(name, damage, needles, damaged):
    check_ground_truth(Dataset(damaged))  # the intact truth passes
    damage(damaged)
    with pytest.raises(InputError) as e:
        check_ground_truth(Dataset(damaged))
    line = str(e.value)
    assert "\n" not in line and line.startswith(str(damaged))
    for n in needles:
        assert n in line, (n, line)


# ---------------------------------------------------------------- what valid input still gives
def test_cameras_json_is_read_once(wolf, monkeypatch):
    from avatar_steps import dataset

    calls = []
    real = dataset.read_cameras
    monkeypatch.setattr(dataset, "read_cameras", lambda p: calls.append(p) or real(p))
    ds = Dataset(wolf)
    stubs = view_stubs(ds)
    cams, _ = dataset_cameras(ds, [np.ones((c.height, c.width), bool) for c in stubs])
    assert len(calls) == 1 and len(cams) == 8


def test_yaml_anchors_aliases_and_merges_still_load(tmp_path):
    text = "base: &b {x: 1, y: [1, 2]}\nother:\n  <<: *b\n  y: [3]\nlist: [*b, *b]\nwhen: 2024-01-02\n"
    (tmp_path / "a.yaml").write_text(text)
    assert io.read_yaml(tmp_path / "a.yaml") == yaml.safe_load(text)

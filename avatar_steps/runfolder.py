"""The run folder: its file names, and the readers and writers of the files the stages hand on.

A run folder ``{results}/{dataset}/v{views}_r{resolution}/`` (``docs/conventions.md``) holds
every output of one reconstruction. Its names live here and nowhere else: the workflow's rules
take them from this module (``workflow/rules/common.smk``), the commands read and write through
the functions below. Every writer is atomic (``avatar_steps.io``).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import shutil
import signal
from pathlib import Path

import cv2
import numpy as np

from avatar_steps import hull as hull_mod
from avatar_steps import interrupts, io
from avatar_steps.errors import InputError, require
from avatar_steps.reference import PART_COLORS
from avatar_steps.skirt import layer_parts

# ---------------------------------------------------------------- the segment folder ({results}/{dataset}/silhouettes)
SEGMENT_INFO = "segment.json"
CALIBRATION = "calibration.json"

# ---------------------------------------------------------------- the run folder
MASKS = "masks"
CAMERAS = "cameras.json"
HULL = "hull.npz"
HULL_MESH = "hull_mesh.ply"
TIMINGS = "timings.json"
SLICES = "slices.json"
SKELETON = "skeleton.json"
ALIGNED = "aligned.ply"
ALIGNED_INFO = "aligned.json"
REFERENCE = "reference"
REFERENCE_INFO = "reference/render.json"
PARTS = "parts"
PARTS_INFO = "parts/divide.json"
AVATAR_PAPER = "avatar_paper.ply"
AVATAR_REFINED = "avatar_refined.ply"
PAPER_INFO = "avatar_paper.json"
AVATAR_FIT = "avatar_fit.ply"
AVATAR_BODY = "avatar_body.ply"  # the fitted body model before the fit's free-form layer
FIT_INFO = "fit.json"
AVATAR_SHAPE = "avatar_shape.ply"
SHAPE_INFO = "avatar_shape.json"
AVATAR = "avatar.ply"
COLOR_INFO = "color.json"
GLB = "avatar.glb"
TEXTURE = "avatar_texture.png"  # the baked texture over the atlas (also the OBJ's map_Kd)
ATLAS = "avatar_atlas.npz"  # vertex, faces, uv: texture.Atlas
OBJ = "avatar.obj"
MTL = "avatar.mtl"
METRICS = "metrics.json"
FAILED = "FAILED.json"
FIGURES = "figures"
RUN_INFO = "run.json"  # reconstruct: options, input digests, files written, complete (written last)

# What the stages after the visual hull write: a hull stage starting a run folder again removes
# them, so that no file of an earlier run stays beside the new hull.
LATER_STAGES = (
    SLICES,
    SKELETON,
    ALIGNED,
    ALIGNED_INFO,
    REFERENCE,
    PARTS,
    AVATAR_PAPER,
    AVATAR_REFINED,
    PAPER_INFO,
    AVATAR_FIT,
    AVATAR_BODY,
    FIT_INFO,
    AVATAR_SHAPE,
    SHAPE_INFO,
    AVATAR,
    COLOR_INFO,
    TEXTURE,
    ATLAS,
    GLB,
    OBJ,
    MTL,
    METRICS,
    FAILED,
    FIGURES,
    RUN_INFO,
)
# An existing folder holding one of these is a run folder that a new run may replace whole.
RUN_MARKERS = (RUN_INFO, HULL, TIMINGS, FAILED)

# The paper's mapping's candidates: avatar_<name>.ply for name in ("paper", "refined").
CANDIDATE = "avatar_{}.ply"

GREY = 200  # the uncoloured avatars' grey (0..255)


def grey(n: int) -> np.ndarray:
    """(n, 3) uint8: the colour of an avatar before the color stage."""
    return np.full((n, 3), GREY, np.uint8)


# ---------------------------------------------------------------- silhouettes and cameras
def mask_path(folder: Path, vid: str) -> Path:
    return Path(folder) / MASKS / f"{vid}.png"


def read_masks(folder: Path, cams) -> list:
    """The silhouettes ``folder/masks/<id>.png`` of the given cameras, (H, W) bool each."""
    return [io.read_mask(mask_path(folder, c.id), (c.width, c.height)) for c in cams]


def write_masks(folder: Path, cams, masks) -> None:
    """``folder/<id>.png`` for every camera, written as one folder (atomically)."""
    with io.atomic_path(folder) as tmp:
        tmp.mkdir(parents=True)
        for c, m in zip(cams, masks):
            io.write_mask(tmp / f"{c.id}.png", m)


def read_cameras(run: Path) -> list:
    return io.read_cameras(Path(run) / CAMERAS)


# ---------------------------------------------------------------- hull
def write_hull_outputs(
    out: Path, cams, masks, h, timings: dict, backend: str, conservative: bool, mesh=None, left_out=()
) -> None:
    """The visual hull stage's outputs: masks/, cameras.json, hull.npz, hull_mesh.ply, timings.json
    (with ``views_left_out``, the ids of views the hull left out, where there are any)."""
    out.mkdir(parents=True, exist_ok=True)
    write_masks(out / MASKS, cams, masks)
    io.write_cameras(out / CAMERAS, cams)
    extra = {"backend": np.array(backend), "conservative": np.array(bool(conservative))}
    io.write_hull(out / HULL, h.occupancy, h.grid.origin, h.grid.voxel_size, **extra)
    v, f = mesh if mesh is not None else hull_mod.hull_mesh(h.occupancy, h.grid.origin, h.grid.voxel_size)
    io.write_ply(out / HULL_MESH, v, f)
    io.write_json(out / TIMINGS, {"timings_s": timings, **({"views_left_out": list(left_out)} if left_out else {})})


def read_hull_grid(run: Path):
    """(occupancy (X, Y, Z) bool, hull.Grid) of a run's non-empty hull."""
    occ, origin, vs = io.read_hull(run / HULL)
    require(bool(occ.any()), run / HULL, "occupancy", "a non-empty hull (no voxel is inside)")
    return occ, hull_mod.Grid(origin, vs, occ.shape)


# ---------------------------------------------------------------- reference
def write_aligned(run: Path, al, info: dict) -> None:
    """aligned.ply (a part label and its colour per vertex) and aligned.json (``info``)."""
    io.write_ply(
        run / ALIGNED,
        al.vertices,
        al.faces,
        colors=PART_COLORS[al.parts],
        vertex_attributes={"part": al.parts.astype(np.int32)},
    )
    io.write_json(run / ALIGNED_INFO, info)


def read_aligned(run: Path):
    """(vertices, faces, part per vertex) of aligned.ply."""
    V, F, _, attrs = io.read_mesh(run / ALIGNED, field="aligned reference")
    require("part" in attrs, run / ALIGNED, "part", "a body-part label per vertex (from align_reference)")
    return V, F, attrs["part"].astype(np.int64)


def read_start(run: Path) -> dict:
    """The aligned reference's state (aligned.json) a fit starts from."""
    info = io.read_json(run / ALIGNED_INFO)
    for k, shape in (("shape", (6,)), ("body_pose", (64, 3)), ("rotation", (3, 3)), ("translation", (3,))):
        a = np.asarray(info.get(k, []), float)
        require(
            a.shape == shape and np.all(np.isfinite(a)),
            run / ALIGNED_INFO,
            k,
            f"an array of shape {shape} (from align_reference)",
        )
    require(
        isinstance(info.get("scale"), (int, float)) and info["scale"] > 0,
        run / ALIGNED_INFO,
        "scale",
        "a positive number",
    )
    return info


def part_colors(m: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8: a part map (-1 off) in the parts' colours, black off the body."""
    return np.where((m >= 0)[..., None], PART_COLORS[np.maximum(m, 0)], 0).astype(np.uint8)


def write_reference_views(out: Path, cams, views, elapsed: float) -> None:
    """reference/<id>.npz (mask, part, depth, face, vertex), <id>_parts.png and render.json."""
    with io.atomic_path(out) as tmp:
        tmp.mkdir(parents=True)
        for c, v in zip(cams, views):
            io.write_npz(
                tmp / f"{c.id}.npz",
                mask=v.mask,
                part=v.part.astype(np.int8),
                depth=v.depth,
                face=v.face,
                vertex=v.vertex,
            )
            img = np.where(v.mask[..., None], PART_COLORS[np.maximum(v.part, 0)], 0).astype(np.uint8)
            io.write_png(tmp / f"{c.id}_parts.png", img)
        io.write_json(tmp / "render.json", {"views": [c.id for c in cams], "elapsed_s": elapsed})


def read_reference_views(run: Path, cams):
    """Per camera, the reference's part map (-1 off) and depth map from reference/<id>.npz."""
    parts, depths = [], []
    for c in cams:
        p = run / REFERENCE / f"{c.id}.npz"
        require(p.is_file(), p, "(file)", "the reference rendering of this view (render_reference)")
        with np.load(p) as z:
            require(z["part"].shape == (c.height, c.width), p, "part", f"a {c.width}x{c.height} map")
            parts.append(z["part"].astype(np.int64))
            depths.append(z["depth"])
    return parts, depths


def read_reference_masks(run: Path, cams) -> list:
    """The aligned reference's silhouette per camera (reference/<id>.npz)."""
    out = []
    for c in cams:
        with np.load(run / REFERENCE / f"{c.id}.npz") as z:
            out.append(z["mask"])
    return out


# ---------------------------------------------------------------- the subject's body parts
def write_part_maps(out: Path, cams, maps, elapsed: float) -> None:
    """parts/<id>.png (0 off, k + 1 part k), parts/<id>_color.png and parts/divide.json."""
    with io.atomic_path(out) as tmp:
        tmp.mkdir(parents=True)
        for c, m in zip(cams, maps):
            io.write_png(tmp / f"{c.id}.png", (m.astype(np.int16) + 1).astype(np.uint8))
            io.write_png(tmp / f"{c.id}_color.png", part_colors(m))
        io.write_json(tmp / "divide.json", {"views": [c.id for c in cams], "elapsed_s": elapsed})


def read_part_maps(folder: Path, cams) -> list:
    """Per camera, the subject's part map (H, W) int64, -1 off the silhouette."""
    maps = []
    for c in cams:
        p = folder / f"{c.id}.png"
        require(p.is_file(), p, "(file)", "a part map from divide_parts")
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        require(img is not None and img.shape == (c.height, c.width), p, "part map", f"a {c.width}x{c.height} PNG")
        maps.append(img.astype(np.int64) - 1)
    return maps


# ---------------------------------------------------------------- avatars
def write_candidate(run: Path, name: str, X, F, attrs: dict) -> None:
    """avatar_<name>.ply: one of the paper's mapping's avatars, grey, with its attributes."""
    io.write_ply(run / CANDIDATE.format(name), X, F, colors=grey(len(X)), vertex_attributes=attrs)


def write_fit(run: Path, res, V, F, parts, extra: dict) -> None:
    """avatar_fit.ply (grey, a part label per vertex), avatar_body.ply (the same topology: the body
    under the clothes, ``res.under_vertices``, where the fit says clothes are worn, else the body
    before the free-form layer, ``res.body_vertices``) and fit.json (the fitted body's parameters)."""
    lp = layer_parts(parts, V)
    io.write_ply(run / AVATAR_FIT, V, F, colors=grey(len(V)), vertex_attributes={"part": lp.astype(np.int32)})
    if res.body_vertices is not None:
        B = res.body_vertices if res.under_vertices is None else res.under_vertices
        BF = F if res.body_faces is None else res.body_faces
        io.write_ply(run / AVATAR_BODY, B, BF, colors=grey(len(B)), vertex_attributes={"part": parts.astype(np.int32)})
    io.write_json(
        run / FIT_INFO,
        {
            "method": "fit",
            "shape": res.shape,
            "body_pose": res.body_pose,
            "similarity": res.similarity,
            "joints": res.joints,
            "cost": res.cost,
            "evaluations": res.evaluations,
            "rms_px": res.rms_px,
            **extra,
        },
    )


# ---------------------------------------------------------------- a whole run folder at once
def clear_later_stages(run: Path) -> list:
    """Remove the files of the stages after the hull from ``run`` (an earlier run's); their names."""
    interrupts.check()  # a Ctrl-C that a library swallowed: remove nothing
    gone = []
    for name in LATER_STAGES:
        p = Path(run) / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()
        else:
            continue
        gone.append(name)
    return gone


def _sibling(out: Path, what: str) -> Path:
    return out.with_name(f".{out.name}.{what}")


@contextlib.contextmanager
def run_lock(out):
    """Hold ``.OUT.lock`` beside the run folder ``out`` (``fcntl.flock``, not waiting): a second
    process writing the same folder gets an InputError. The lock file goes when released."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    path = _sibling(out, "lock")
    while True:
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            raise InputError(
                out, "(lock)", f"no other run writing this folder (another avatar_steps process holds {path.name})"
            ) from None
        try:  # the holder before us may have removed the file we locked: lock the one there now
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        _remove_stale(out)
        yield path
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        os.close(fd)


def _remove_stale(out: Path) -> None:
    """The temporary folders of a run killed (``kill -9``) before its end; an earlier run folder
    that such a run had renamed aside is put back."""
    for p in sorted(out.parent.iterdir()):
        if p.name.startswith(f".{out.name}.old-") and not out.exists():
            os.rename(p, out)
        elif p.name.startswith((f".{out.name}.tmp-", f".{out.name}.old-")):
            shutil.rmtree(p, ignore_errors=True)


@contextlib.contextmanager
def staged_run(out):
    """Yield a temporary sibling folder ``.OUT.tmp-PID`` to write a whole run into; on success it
    replaces ``out`` whole (an earlier run folder is renamed aside, the new one renamed in, the
    old one removed), so that ``out`` is never a mix of two runs or half a run. On any failure or
    interruption the temporary folder is removed and ``out`` stays as it was. Hold
    :func:`run_lock` around it."""
    out = Path(out)
    tmp = _sibling(out, f"tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        yield tmp
        interrupts.check()  # a Ctrl-C that a library swallowed: the old run stays
        _swap(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _swap(tmp: Path, out: Path) -> None:
    """Put ``tmp`` in the place of ``out``, with Ctrl-C held back until it is done."""
    stop = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, stop)
    try:
        old = None
        if out.exists() or out.is_symlink():
            old = _sibling(out, f"old-{os.getpid()}")
            os.rename(out, old)
        try:
            os.rename(tmp, out)
        except BaseException:
            if old is not None:
                os.rename(old, out)
            raise
        if old is not None:
            if old.is_dir() and not old.is_symlink():
                shutil.rmtree(old, ignore_errors=True)
            else:
                old.unlink()
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, stop)


def sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_run_info(run: Path, info: dict) -> None:
    """run.json, written last: ``info`` (options, input digests), every file of the folder, and
    ``complete: true``. A folder without it, or with a listed file missing, is not a whole run."""
    run = Path(run)
    files = sorted(p.relative_to(run).as_posix() for p in run.rglob("*") if p.is_file() and p.name != RUN_INFO)
    io.write_json(run / RUN_INFO, {**info, "files": files, "complete": True})


# ---------------------------------------------------------------- the texture map
def write_texture(run: Path, atlas, texture: np.ndarray) -> None:
    """avatar_texture.png and avatar_atlas.npz (the texture.Atlas it is laid over)."""
    io.write_png(Path(run) / TEXTURE, texture)
    io.write_npz(Path(run) / ATLAS, vertex=atlas.vertex, faces=atlas.faces, uv=atlas.uv)


def read_texture(run: Path, n_vertices: int, n_faces: int):
    """(texture.Atlas, texture (S, S, 3) uint8) of a run, or (None, None) where none was baked."""
    from avatar_steps.texture import Atlas

    path = Path(run) / ATLAS
    if not path.is_file() or not (Path(run) / TEXTURE).is_file():
        return None, None
    try:
        io.untrusted.npz_headers(path, ("vertex", "faces", "uv"), io.MAX_ARRAY_ELEMENTS)
        with np.load(path) as z:
            atlas = Atlas(z["vertex"].astype(np.int64), z["faces"].astype(np.int64), z["uv"].astype(np.float32))
    except InputError:
        raise
    except Exception:
        raise InputError(path, "(file)", "a readable .npz archive") from None
    m = len(atlas.vertex)
    ok = atlas.faces.shape == (n_faces, 3) and atlas.uv.shape == (m, 2) and m >= n_vertices
    require(ok and atlas.faces.min() >= 0 and atlas.faces.max() < m, path, "faces", "the avatar's triangles over uv")
    require(np.array_equal(atlas.vertex[:n_vertices], np.arange(n_vertices)), path, "vertex", "the avatar's first")
    require(atlas.vertex.max() < n_vertices, path, "vertex", f"indices below {n_vertices}")
    tex = io.read_image(Path(run) / TEXTURE, field="texture")
    require(tex.shape[0] == tex.shape[1], Path(run) / TEXTURE, "(size)", "a square image")
    return atlas, tex

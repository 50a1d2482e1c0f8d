"""Reading and writing every file format of the project, at the edge.

One loader per format. Every writer is atomic (a temporary name in the same
folder, then ``os.replace``) and checks what it wrote before the rename, so that a
failed job (a full disk) leaves nothing half-written and the old file in place.
Every loader turns bad input into :class:`~avatar_steps.errors.InputError`, and
bounds what it reads (the limits below) before it parses or decodes anything.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import yaml

from avatar_steps import interrupts, ply, untrusted
from avatar_steps.cameras import Camera
from avatar_steps.errors import InputError, require

REPO_ROOT = Path(__file__).resolve().parents[1]
SCHEMA_DIR = REPO_ROOT / "workflow" / "schemas"
VIEW_ID = re.compile(r"[A-Za-z0-9_-]+")  # always with fullmatch: "$" would let a final newline through
MAX_PIXELS = 64 * 10**6  # per view: 16 bytes a pixel while images, masks, depth and labels are held
# What a reader accepts, checked before it parses (docs/reliability.md, "Limits").
MAX_YAML_BYTES = 2**20  # dataset.yaml, synthetic specs, workflow configs: 1 MiB
MAX_CAMERAS_BYTES = 16 * 2**20  # cameras.json: 16 MiB (some 20 000 cameras)
MAX_JSON_BYTES = 64 * 2**20  # any other JSON (gt/joints.json, a run folder's files)
MAX_DEPTH = 32  # nested lists and mappings in any JSON or YAML file
MAX_YAML_VALUES = 10**6  # values of a YAML file with its aliases expanded
MAX_IMAGE_BYTES = 2**30  # an image file (its pixels are bounded by MAX_PIXELS)
MAX_MESH_BYTES = 2**30  # a PLY mesh
MAX_ARRAY_ELEMENTS = 2**31  # an array of an .npz file (a 1024^3 hull is 2^30)
FOCAL_RANGE = (1e-3, 1e3)  # fx, fy in units of the image's larger side
MAX_PRINCIPAL_OFFSET = 10.0  # cx, cy at most this many image sizes from the image's centre


def _write_failed(path, what: str, why: str = "") -> InputError:
    return InputError(path, "(write)", f"{what} written in full (disk full or not writable?{' ' + why if why else ''})")


# ---------------------------------------------------------------- atomic output
@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    Works for files and folders. The suffix is kept so that writers that
    infer the format from the name (cv2, trimesh, numpy) still do. A file that is
    missing or empty after the writer, or an OSError (a full disk), is an
    :class:`InputError` naming ``path``; the old ``path`` is then left as it was.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        if not tmp.is_dir() and (not tmp.is_file() or tmp.stat().st_size == 0):
            raise _write_failed(path, "a file", "(nothing was written)")
        interrupts.check()  # a Ctrl-C that a library swallowed: write nothing
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except OSError as e:
        raise _write_failed(path, "a file", f"({e.strerror or e})") from None
    except InputError as e:  # a file inside a folder being written: name it where it would land
        if not e.file.startswith(str(tmp) + os.sep):
            raise
        raise InputError(str(path) + e.file[len(str(tmp)) :], e.field, e.expected) from None
    finally:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        elif tmp.exists():
            tmp.unlink()


def _write_bytes(tmp: Path, data: bytes, path, what: str) -> None:
    tmp.write_bytes(data)
    if tmp.stat().st_size != len(data):
        raise _write_failed(path, what)


def write_json(path, data) -> None:
    text = (json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n").encode()
    with atomic_path(path) as tmp:
        _write_bytes(tmp, text, path, "a JSON file")


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None  # JSON has no infinity or NaN: null
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _imwrite(path, img: np.ndarray, what: str, params=()) -> None:
    """cv2.imwrite through atomic_path, checked: its status, and the file decodes to the shape."""
    import cv2

    with atomic_path(path) as tmp:
        with untrusted.quiet_codecs():  # libpng's "Write Error" on a full disk
            ok = cv2.imwrite(str(tmp), img, list(params))
            back = cv2.imread(str(tmp), cv2.IMREAD_UNCHANGED) if ok else None
        if back is None or back.shape != img.shape:
            raise _write_failed(path, what)


def write_png(path, image: np.ndarray) -> None:
    """Write an RGB (H, W, 3) or grey (H, W) uint8 image."""
    img = np.ascontiguousarray(image)
    if img.ndim == 3:
        img = np.ascontiguousarray(img[..., ::-1])
    _imwrite(path, img, "a PNG image")


def write_jpeg(path, image: np.ndarray, quality: int = 90) -> None:
    """Write an RGB (H, W, 3) uint8 image as JPEG."""
    import cv2

    _imwrite(path, np.ascontiguousarray(image[..., ::-1]), "a JPEG image", [cv2.IMWRITE_JPEG_QUALITY, int(quality)])


def write_ply(path, vertices, faces=None, colors=None, vertex_attributes=None) -> None:
    """Write a triangle mesh (or, without faces, a point cloud) as binary PLY (:func:`avatar_steps.ply.encode`).

    ``colors`` is (N, 3) uint8 RGB; ``vertex_attributes`` extra per-vertex arrays.
    """
    data = ply.encode(vertices, faces, colors, vertex_attributes)
    with atomic_path(path) as tmp:
        _write_bytes(tmp, data, path, "a PLY mesh")


# ---------------------------------------------------------------- validation
@functools.cache
def load_schema(name: str) -> dict:
    return yaml.safe_load((SCHEMA_DIR / name).read_text())


def validate(data, schema_name: str, file) -> None:
    """Validate against ``workflow/schemas/<schema_name>``; first error as one line.

    Before the schema: keys are text, nesting is bounded and (but in cameras.json, which
    says which matrix) numbers are finite. After it, a workflow config's dataset names are
    unique (a dict by name would keep only the last)."""
    import jsonschema

    if schema_name != "cameras.schema.yaml":  # JSON (cameras.json) has text keys only
        untrusted.check_values(data, file, "", 0, MAX_DEPTH)
    schema = load_schema(schema_name)
    validator = jsonschema.Draft202012Validator(schema)
    # The shallowest of the first errors (a list of 300 000 wrong items has as many errors).
    first = itertools.islice(validator.iter_errors(data), 1000)
    errors = sorted(first, key=lambda e: (len(e.absolute_path), list(map(str, e.absolute_path))))
    if errors:
        raise untrusted.schema_error(errors[0], file)
    if schema_name == "config.schema.yaml":
        names = {}
        for i, d in enumerate(data["datasets"]):
            if d["name"] in names:
                raise InputError(
                    file,
                    f"datasets[{i}].name",
                    f"unique dataset names ('{d['name']}' is datasets[{names[d['name']]}] too)",
                )
            names[d["name"]] = i


# ---------------------------------------------------------------- JSON and YAML
def read_yaml(path, max_bytes: int = MAX_YAML_BYTES) -> dict:
    """A YAML mapping: at most ``max_bytes``, UTF-8, nesting and aliases bounded, unique keys."""
    path = Path(path)
    text = untrusted.utf8(untrusted.read_bytes(path, "YAML", max_bytes), path)
    data = untrusted.load_yaml(text, path, MAX_DEPTH, MAX_YAML_VALUES)
    require(isinstance(data, dict), path, "(top level)", "a mapping")
    return data


def read_json(path, max_bytes: int = MAX_JSON_BYTES):
    """A JSON document: at most ``max_bytes``, UTF-8, nesting bounded (before parsing), unique keys."""
    path = Path(path)
    data = untrusted.read_bytes(path, "JSON", max_bytes)
    text = untrusted.utf8(data, path)
    untrusted.json_depth(data, path, MAX_DEPTH)
    try:
        return json.loads(text, object_pairs_hook=untrusted.unique_keys)
    except json.JSONDecodeError as e:
        raise InputError(path, f"line {e.lineno}", f"valid JSON ({e.msg})") from None
    except untrusted.DuplicateKey as e:
        raise InputError(path, "(file)", str(e)) from None
    except (ValueError, RecursionError) as e:  # a number of over 4300 digits
        raise InputError(path, "(file)", f"valid JSON ({untrusted.short(e)})") from None


# ---------------------------------------------------------------- cameras
def read_cameras(path) -> list[Camera]:
    """Load and check ``cameras.json``: schema, finite and plausible values, proper rotations."""
    path = Path(path)
    data = read_json(path, MAX_CAMERAS_BYTES)
    validate(data, "cameras.schema.yaml", path)
    cams = []
    seen = set()
    for i, v in enumerate(data["views"]):
        f = f"views[{i}]"
        require(bool(VIEW_ID.fullmatch(v["id"])), path, f"{f}.id", "letters, digits, '_' and '-'")
        K = np.asarray(v["K"], float)
        R = np.asarray(v["R"], float)
        t = np.asarray(v["t"], float)
        w, h = int(v["width"]), int(v["height"])
        for name, a in (("K", K), ("R", R), ("t", t)):
            require(np.all(np.isfinite(a)), path, f"{f}.{name}", "finite numbers (found NaN or infinity)")
        require(K[0, 0] > 0 and K[1, 1] > 0, path, f"{f}.K", "positive focal lengths K[0][0], K[1][1]")
        lo, hi = (r * max(w, h) for r in FOCAL_RANGE)
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        why = f"{FOCAL_RANGE[0]:g} to {FOCAL_RANGE[1]:g} times the larger side of {w}x{h}; found {fx:g}, {fy:g}"
        require(lo <= fx <= hi and lo <= fy <= hi, path, f"{f}.K", f"focal lengths from {lo:g} to {hi:g} px ({why})")
        off = MAX_PRINCIPAL_OFFSET
        ok = abs(cx - (w - 1) / 2) <= off * w and abs(cy - (h - 1) / 2) <= off * h
        require(
            ok, path, f"{f}.K", f"a principal point within {off:g} image sizes of the centre (found {cx:g}, {cy:g})"
        )
        require(np.allclose(K[2], [0, 0, 1]), path, f"{f}.K", "last row [0, 0, 1]")
        require(np.allclose(R @ R.T, np.eye(3), atol=1e-4), path, f"{f}.R", "an orthonormal rotation (R R^T = I)")
        require(abs(np.linalg.det(R) - 1) < 1e-4, path, f"{f}.R", "a proper rotation (det +1)")
        require(v["id"] not in seen, path, f"{f}.id", f"unique view ids ('{v['id']}' repeats)")
        require(
            w * h <= MAX_PIXELS,
            path,
            f"{f}.width",
            f"an image of at most {MAX_PIXELS // 10**6} megapixels (a "
            f"{w}x{h} view needs {w * h * 16 / 2**30:.1f} GiB while the stages work on it)",
        )
        seen.add(v["id"])
        dist = v.get("dist")
        if dist is not None:
            dist = np.asarray(dist, float)
            require(np.all(np.isfinite(dist)), path, f"{f}.dist", "finite numbers")
        cams.append(Camera(v["id"], w, h, K, R, t, dist))
    return cams


def cameras_to_json(cams: list[Camera]) -> dict:
    views = []
    for c in cams:
        d = {"id": c.id, "width": c.width, "height": c.height, "K": c.K, "R": c.R, "t": c.t}
        if c.dist is not None:
            d["dist"] = c.dist
        views.append(d)
    return {"views": views}


def write_cameras(path, cams: list[Camera]) -> None:
    write_json(path, cameras_to_json(cams))


# ---------------------------------------------------------------- images
def image_size(path, field="image") -> tuple[int, int]:
    """(width, height) of a PNG or JPEG from its header, checked as :func:`untrusted.image_header`
    does (whole, not corrupt, at most MAX_PIXELS), before anything is decoded."""
    return untrusted.image_header(Path(path), field, MAX_IMAGE_BYTES, MAX_PIXELS)


def _decode(path: Path, flags, expect_size, field: str) -> np.ndarray:
    """Check the header (and the size against ``expect_size``), then decode quietly."""
    import cv2

    w, h = image_size(path, field)
    if expect_size is not None:
        ew, eh = expect_size
        require((w, h) == (ew, eh), path, field, f"size {ew}x{eh} as in cameras.json (found {w}x{h})")
    with untrusted.quiet_codecs():
        img = cv2.imread(str(path), flags)
    require(img is not None, path, field, "a decodable PNG or JPEG image")
    require(
        img.shape[:2] == (h, w), path, field, f"size {w}x{h} as its header says (decoded {img.shape[1]}x{img.shape[0]})"
    )
    return img


def read_image(path, expect_size=None, field="image") -> np.ndarray:
    """Read an RGB image (PNG or JPEG) as (H, W, 3) uint8; check its size before decoding it."""
    import cv2

    img = _decode(Path(path), cv2.IMREAD_UNCHANGED, expect_size, field)
    if img.dtype != np.uint8:
        img = (img / 256).astype(np.uint8) if img.dtype == np.uint16 else img.astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    require(img.shape[2] in (3, 4), path, field, f"1, 3 or 4 channels (found {img.shape[2]})")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB if img.shape[2] == 3 else cv2.COLOR_BGRA2RGB)


def read_mask(path, expect_size=None, field="mask") -> np.ndarray:
    """Read a silhouette as (H, W) bool (foreground where the value is >= 128)."""
    import cv2

    return _decode(Path(path), cv2.IMREAD_GRAYSCALE, expect_size, field) >= 128


def write_mask(path, mask: np.ndarray) -> None:
    write_png(path, np.where(mask, 255, 0).astype(np.uint8))


# ---------------------------------------------------------------- hull
def write_npz(path, **arrays) -> None:
    """A compressed .npz that is byte-identical for identical arrays (fixed zip timestamps),
    readable by ``np.load``."""
    import zipfile

    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for name, a in arrays.items():
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                with z.open(info, "w", force_zip64=True) as f:
                    np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)
        with zipfile.ZipFile(tmp) as z:  # its directory, at the end of the file, was written
            if z.namelist() != [f"{name}.npy" for name in arrays]:
                raise _write_failed(path, "an .npz archive")


def write_hull(path, occupancy: np.ndarray, origin, voxel_size: float, **extra) -> None:
    write_npz(
        path,
        occupancy=occupancy.astype(np.uint8),
        origin=np.asarray(origin, float),
        voxel_size=np.float64(voxel_size),
        **extra,
    )


def read_hull(path):
    """Load ``hull.npz``: (occupancy bool [nx, ny, nz], origin (3,), voxel_size)."""
    path = Path(path)
    try:
        require(path.is_file(), path, "(file)", "an existing hull.npz")
        untrusted.npz_headers(path, ("occupancy", "origin", "voxel_size"), MAX_ARRAY_ELEMENTS)
        with np.load(path) as z:
            occ = z["occupancy"].astype(bool)
            origin = np.asarray(z["origin"], float)
            vs = np.asarray(z["voxel_size"], float)
    except InputError:
        raise
    except Exception:
        raise InputError(path, "(file)", "a readable .npz archive") from None
    require(occ.ndim == 3, path, "occupancy", "a 3D array [nx, ny, nz]")
    require(origin.shape == (3,) and np.all(np.isfinite(origin)), path, "origin", "3 finite numbers")
    require(vs.size == 1 and np.isfinite(vs).all() and vs.item() > 0, path, "voxel_size", "a positive number")
    return occ, origin, float(vs.item())


# ---------------------------------------------------------------- meshes
def read_mesh(path, field="mesh"):
    """Load a PLY mesh: (vertices (N, 3), faces (F, 3), colors (N, 3) uint8 or None, attributes).

    ``attributes`` holds the extra per-vertex PLY properties (e.g. ``part``). The layout the
    project writes is unpacked by NumPy (:func:`avatar_steps.ply.decode`), any other by trimesh.
    """
    path = Path(path)
    try:
        require(path.is_file(), path, field, "an existing PLY mesh")
        size = path.stat().st_size
        require(size <= MAX_MESH_BYTES, path, field, f"a PLY file of at most {untrusted.size_text(MAX_MESH_BYTES)}")
        data = path.read_bytes()
        got = ply.decode(data)
        if got is None:
            got = _read_mesh_trimesh(path)
        V, F, colors, attrs = got
    except InputError:
        raise
    except Exception:
        raise InputError(path, field, "a readable PLY mesh") from None
    require(len(V) > 0 and len(F) > 0, path, field, "a mesh with vertices and faces")
    require(V.shape[1:] == (3,) and F.shape[1:] == (3,), path, field, "a triangle mesh (3D vertices)")
    require(bool(np.all(np.isfinite(V))), path, "vertices", "finite coordinates (found NaN or infinity)")
    require(F.min() >= 0 and F.max() < len(V), path, "faces", f"vertex indices from 0 to {len(V) - 1}")
    for name, a in attrs.items():
        require(len(a) == len(V), path, name, f"one value per vertex ({len(V)})")
    return V, F, colors, attrs


def _read_mesh_trimesh(path: Path):
    import trimesh

    m = trimesh.load(path, process=False, force="mesh")
    V = np.asarray(m.vertices, np.float64)
    F = np.asarray(m.faces, np.int64)
    colors = None
    if getattr(m.visual, "kind", None) == "vertex":
        colors = np.asarray(m.visual.vertex_colors)[:, :3].astype(np.uint8)
    attrs = {}
    raw = m.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    # A structured array from a binary file, a dict of columns from an ASCII one.
    names = (raw.dtype.names or ()) if hasattr(raw, "dtype") else tuple(raw) if isinstance(raw, dict) else ()
    for name in names:
        if name not in ("x", "y", "z", "red", "green", "blue", "alpha"):
            attrs[name] = np.asarray(raw[name]).ravel()
    return V, F, colors, attrs

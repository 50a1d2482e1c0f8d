"""Reading and writing every file format of the project, at the edge.

One loader per format. Every writer is atomic (a temporary name in the same
folder, then ``os.replace``) so that a failed job leaves nothing half-written.
Every loader turns bad input into :class:`~avatar_steps.errors.InputError`.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import yaml

from avatar_steps.cameras import Camera
from avatar_steps.errors import InputError, require

REPO_ROOT = Path(__file__).resolve().parents[1]
SCHEMA_DIR = REPO_ROOT / "workflow" / "schemas"
VIEW_ID = re.compile(r"^[A-Za-z0-9_-]+$")
MAX_PIXELS = 64 * 10**6  # per view: 16 bytes a pixel while images, masks, depth and labels are held


# ---------------------------------------------------------------- atomic output
@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    Works for files and folders. The suffix is kept so that writers that
    infer the format from the name (cv2, trimesh, numpy) still do.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        yield tmp
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        os.replace(tmp, path)
    finally:
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        elif tmp.exists():
            tmp.unlink()


def write_json(path, data) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n")


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_png(path, image: np.ndarray) -> None:
    """Write an RGB (H, W, 3) or grey (H, W) uint8 image."""
    import cv2

    img = np.ascontiguousarray(image)
    if img.ndim == 3:
        img = img[..., ::-1]
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), img):
            raise OSError(f"{path}: could not write image")


def write_jpeg(path, image: np.ndarray, quality: int = 90) -> None:
    """Write an RGB (H, W, 3) uint8 image as JPEG."""
    import cv2

    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)]):
            raise OSError(f"{path}: could not write image")


def write_ply(path, vertices, faces=None, colors=None, vertex_attributes=None) -> None:
    """Write a mesh (or point cloud) as binary PLY through trimesh.

    ``colors`` is (N, 3) uint8 RGB; ``vertex_attributes`` extra per-vertex arrays.
    """
    import trimesh

    if faces is None:
        obj = trimesh.PointCloud(np.asarray(vertices), colors=colors)
    else:
        obj = trimesh.Trimesh(np.asarray(vertices), np.asarray(faces), process=False)
        if colors is not None:
            obj.visual.vertex_colors = np.hstack(
                [np.asarray(colors, np.uint8), np.full((len(colors), 1), 255, np.uint8)]
            )
        for k, v in (vertex_attributes or {}).items():
            obj.vertex_attributes[k] = np.asarray(v)
    with atomic_path(path) as tmp:
        obj.export(str(tmp), file_type="ply")


# ---------------------------------------------------------------- validation
def load_schema(name: str) -> dict:
    return yaml.safe_load((SCHEMA_DIR / name).read_text())


def validate(data, schema_name: str, file) -> None:
    """Validate against ``workflow/schemas/<schema_name>``; first error as one line."""
    import jsonschema

    schema = load_schema(schema_name)
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(data), key=lambda e: (len(e.absolute_path), list(map(str, e.absolute_path))))
    if errors:
        e = errors[0]
        field = _field_name(e.absolute_path) or "(top level)"
        if e.validator == "additionalProperties":
            extra = sorted(set(e.instance) - set(e.schema.get("properties", {})))
            raise InputError(
                file,
                ".".join([field] + extra[:1]) if field != "(top level)" else extra[0],
                f"unknown field (allowed: {', '.join(sorted(e.schema.get('properties', {})))})",
            )
        if e.validator == "required":
            missing = [r for r in e.validator_value if r not in e.instance]
            name = missing[0] if missing else "?"
            raise InputError(file, f"{field}.{name}" if field != "(top level)" else name, "required field is missing")
        if e.validator == "oneOf" and all("required" in alt for alt in e.validator_value):
            alts = " or ".join("+".join(alt["required"]) for alt in e.validator_value)
            raise InputError(file, field, f"exactly one of: {alts}")
        raise InputError(file, field, _short(e.message))


def _field_name(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _short(msg: str) -> str:
    msg = msg.replace("\n", " ")
    return msg if len(msg) < 200 else msg[:197] + "..."


def read_yaml(path) -> dict:
    path = Path(path)
    require(path.is_file(), path, "(file)", "a readable YAML file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "(file)"
        raise InputError(path, where, f"valid YAML ({getattr(e, 'problem', 'parse error')})") from None
    require(isinstance(data, dict), path, "(top level)", "a mapping")
    return data


def read_json(path) -> dict:
    path = Path(path)
    require(path.is_file(), path, "(file)", "a readable JSON file")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(path, f"line {e.lineno}", f"valid JSON ({e.msg})") from None


# ---------------------------------------------------------------- cameras
def read_cameras(path) -> list[Camera]:
    """Load and check ``cameras.json``: schema, finite values, proper rotations."""
    path = Path(path)
    data = read_json(path)
    validate(data, "cameras.schema.yaml", path)
    cams = []
    seen = set()
    for i, v in enumerate(data["views"]):
        f = f"views[{i}]"
        K = np.asarray(v["K"], float)
        R = np.asarray(v["R"], float)
        t = np.asarray(v["t"], float)
        for name, a in (("K", K), ("R", R), ("t", t)):
            require(np.all(np.isfinite(a)), path, f"{f}.{name}", "finite numbers (found NaN or infinity)")
        require(K[0, 0] > 0 and K[1, 1] > 0, path, f"{f}.K", "positive focal lengths K[0][0], K[1][1]")
        require(np.allclose(K[2], [0, 0, 1]), path, f"{f}.K", "last row [0, 0, 1]")
        require(np.allclose(R @ R.T, np.eye(3), atol=1e-4), path, f"{f}.R", "an orthonormal rotation (R R^T = I)")
        require(abs(np.linalg.det(R) - 1) < 1e-4, path, f"{f}.R", "a proper rotation (det +1)")
        require(v["id"] not in seen, path, f"{f}.id", f"unique view ids ('{v['id']}' repeats)")
        px = int(v["width"]) * int(v["height"])
        require(
            px <= MAX_PIXELS,
            path,
            f"{f}.width",
            f"an image of at most {MAX_PIXELS // 10**6} megapixels (a "
            f"{v['width']}x{v['height']} view needs {px * 16 / 2**30:.1f} GiB while the stages work on it)",
        )
        seen.add(v["id"])
        dist = v.get("dist")
        if dist is not None:
            dist = np.asarray(dist, float)
            require(np.all(np.isfinite(dist)), path, f"{f}.dist", "finite numbers")
        cams.append(Camera(v["id"], int(v["width"]), int(v["height"]), K, R, t, dist))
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
def read_image(path, expect_size=None, field="image") -> np.ndarray:
    """Read an RGB image (PNG or JPEG) as (H, W, 3) uint8; check its size."""
    import cv2

    path = Path(path)
    require(path.is_file(), path, field, "an existing image file")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    require(img is not None, path, field, "a decodable PNG or JPEG image")
    if img.dtype != np.uint8:
        img = (img / 256).astype(np.uint8) if img.dtype == np.uint16 else img.astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    require(img.shape[2] in (3, 4), path, field, f"1, 3 or 4 channels (found {img.shape[2]})")
    img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB if img.shape[2] == 3 else cv2.COLOR_BGRA2RGB)
    if expect_size is not None:
        w, h = expect_size
        require(
            img.shape[:2] == (h, w),
            path,
            field,
            f"size {w}x{h} as in cameras.json (found {img.shape[1]}x{img.shape[0]})",
        )
    return img


def read_mask(path, expect_size=None, field="mask") -> np.ndarray:
    """Read a silhouette as (H, W) bool (foreground where the value is >= 128)."""
    import cv2

    path = Path(path)
    require(path.is_file(), path, field, "an existing mask file")
    m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    require(m is not None, path, field, "a decodable PNG mask")
    if expect_size is not None:
        w, h = expect_size
        require(m.shape == (h, w), path, field, f"size {w}x{h} as in cameras.json (found {m.shape[1]}x{m.shape[0]})")
    return m >= 128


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
    require(path.is_file(), path, "(file)", "an existing hull.npz")
    try:
        with np.load(path) as z:
            occ = z["occupancy"].astype(bool)
            origin = np.asarray(z["origin"], float)
            vs = float(z["voxel_size"])
    except KeyError as e:
        raise InputError(path, str(e).strip("'"), "present in hull.npz") from None
    except Exception:
        raise InputError(path, "(file)", "a readable .npz archive") from None
    require(occ.ndim == 3, path, "occupancy", "a 3D array [nx, ny, nz]")
    require(origin.shape == (3,) and np.all(np.isfinite(origin)), path, "origin", "3 finite numbers")
    require(np.isfinite(vs) and vs > 0, path, "voxel_size", "a positive number")
    return occ, origin, vs


# ---------------------------------------------------------------- meshes
def read_mesh(path, field="mesh"):
    """Load a PLY mesh: (vertices (N, 3), faces (F, 3), colors (N, 3) uint8 or None, attributes).

    ``attributes`` holds the extra per-vertex PLY properties (e.g. ``part``).
    """
    import trimesh

    path = Path(path)
    require(path.is_file(), path, field, "an existing PLY mesh")
    try:
        m = trimesh.load(path, process=False, force="mesh")
    except Exception:
        raise InputError(path, field, "a readable PLY mesh") from None
    V = np.asarray(m.vertices, np.float64)
    F = np.asarray(m.faces, np.int64)
    require(len(V) > 0 and len(F) > 0, path, field, "a mesh with vertices and faces")
    require(bool(np.all(np.isfinite(V))), path, "vertices", "finite coordinates (found NaN or infinity)")
    colors = None
    if getattr(m.visual, "kind", None) == "vertex":
        colors = np.asarray(m.visual.vertex_colors)[:, :3].astype(np.uint8)
    attrs = {}
    raw = m.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    if raw is not None:
        for name in raw.dtype.names:
            if name not in ("x", "y", "z", "red", "green", "blue", "alpha"):
                attrs[name] = np.asarray(raw[name]).ravel()
    return V, F, colors, attrs

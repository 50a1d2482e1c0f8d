"""Camera files of other tools, read into and written from the one :class:`Camera` model.

Every reader returns :class:`Source` views in this project's camera convention (world-to-camera
``x_cam = R X + t``, OpenCV axes x right, y down, z forward, pixel centres at integers,
distortion as OpenCV's ``k1 k2 p1 p2 k3``) but in the *format's own world frame and units*;
the importer then moves them into the pipeline's frame (+Y up, metres, floor y = 0). Each
format's own conventions, as its documentation states them:

- **COLMAP** (``cameras.txt``/``images.txt`` or ``.bin``, read and written by ``pycolmap``):
  ``images`` hold the world-to-camera pose (``cam_from_world``: quaternion QW QX QY QZ and
  TX TY TZ), camera axes as OpenCV's; the image origin is the corner of the top-left pixel, so
  pixel centres are at +0.5: cx and cy lose 0.5 on reading and gain it on writing. Camera models
  SIMPLE_PINHOLE (f cx cy), PINHOLE (fx fy cx cy), SIMPLE_RADIAL (f cx cy k), RADIAL
  (f cx cy k1 k2), OPENCV (fx fy cx cy k1 k2 p1 p2) and FULL_OPENCV with k4..k6 zero.
- **nerfstudio / NeRF** ``transforms.json``: ``transform_matrix`` per frame is camera-to-world
  (4 x 4) in OpenGL camera axes (x right, y up, z backwards); intrinsics ``fl_x fl_y cx cy w h``
  and distortion ``k1 k2 k3 p1 p2`` (``camera_model`` OPENCV) at the top level or per frame;
  pixel centres at +0.5 as COLMAP's (nerfstudio casts rays through ``pixel + 0.5``). The original
  NeRF sets' ``camera_angle_x`` (radians; the principal point then at the centre, the size from
  the image, ``file_path`` without its ``.png``) is read as well.
- **EasyMocap** (OpenCV FileStorage YAML): ``intri.yml`` has ``names`` and per camera ``K_<id>``
  (3 x 3) and ``dist_<id>`` (1 x 5); ``extri.yml`` has ``R_<id>`` (a Rodrigues rotation vector,
  radians) or ``Rot_<id>`` (a matrix) and ``T_<id>``, world-to-camera, OpenCV axes; pixel centres
  at integers (OpenCV's calibration). Images in ``images/<camera>/<frame>.jpg``, masks alike.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avatar_steps.cameras import Camera
from avatar_steps.errors import InputError, require

FORMATS = ("colmap", "nerfstudio", "easymocap")
GL_AXES = np.diag([1.0, -1.0, -1.0])  # OpenGL camera axes <-> OpenCV's (y and z flipped)
IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".PNG", ".JPG", ".JPEG")


@dataclass
class Source:
    """One view as a format gives it: its camera, its image file, optionally a mask file and, for
    EasyMocap, the rotation vector as written (the self-check tries it in degrees)."""

    camera: Camera
    image: Path | None
    mask: Path | None = None
    rotvec: np.ndarray | None = field(default=None)


def view_id(name: str) -> str:
    """A view id from an image or camera name: its stem, other characters than letters, digits,
    ``_`` and ``-`` made ``_``."""
    stem = Path(name).stem if Path(name).suffix in IMAGE_EXTS else Path(name).name
    return re.sub(r"[^A-Za-z0-9_-]", "_", stem) or "view"


def _unique(views: list[Source], path) -> list[Source]:
    seen = {}
    for s in views:
        require(s.camera.id not in seen, path, "views", f"unique view names ('{s.camera.id}' repeats)")
        seen[s.camera.id] = s
    require(bool(views), path, "views", "at least one camera with an image")
    return views


def _K(fx, fy, cx, cy) -> np.ndarray:
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _dist(k1=0.0, k2=0.0, p1=0.0, p2=0.0, k3=0.0):
    d = np.array([k1, k2, p1, p2, k3], float)
    return d if np.any(d) else None


# ---------------------------------------------------------------- COLMAP
def colmap_model_folder(source) -> Path:
    """The COLMAP model folder of ``source``: itself when it holds cameras.txt or cameras.bin,
    else ``sparse/0`` or ``sparse`` below it."""
    source = Path(source)
    for d in (source, source / "sparse" / "0", source / "sparse"):
        if (d / "cameras.txt").is_file() or (d / "cameras.bin").is_file():
            return d
    raise InputError(source, "(folder)", "a COLMAP model folder (cameras.txt/images.txt or cameras.bin/images.bin)")


def read_colmap(source) -> list[Source]:
    """Read a COLMAP sparse model (text or binary) with ``pycolmap``; views in image-id order."""
    import pycolmap

    folder = colmap_model_folder(source)
    try:
        rec = pycolmap.Reconstruction(str(folder))
    except Exception as e:
        raise InputError(
            folder, "(model)", f"a COLMAP model pycolmap reads ({' '.join(str(e).split())[:200]})"
        ) from None
    views = []
    for iid in sorted(rec.images):
        im = rec.images[iid]
        if not im.has_pose:
            continue
        cam = rec.cameras[im.camera_id]
        name, p = cam.model.name, np.asarray(cam.params, float)
        where = f"camera {im.camera_id} ({name})"
        if name == "SIMPLE_PINHOLE":
            K, d = _K(p[0], p[0], p[1], p[2]), None
        elif name == "PINHOLE":
            K, d = _K(*p[:4]), None
        elif name == "SIMPLE_RADIAL":
            K, d = _K(p[0], p[0], p[1], p[2]), _dist(p[3])
        elif name == "RADIAL":
            K, d = _K(p[0], p[0], p[1], p[2]), _dist(p[3], p[4])
        elif name == "OPENCV":
            K, d = _K(*p[:4]), _dist(*p[4:8])
        elif name == "FULL_OPENCV" and not np.any(p[9:12]):
            K, d = _K(*p[:4]), _dist(p[4], p[5], p[6], p[7], p[8])
        else:
            raise InputError(
                folder, where, "a model SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL or OPENCV (a pinhole lens)"
            )
        K[0, 2] -= 0.5  # corner origin -> pixel centres at integers
        K[1, 2] -= 0.5
        M = np.asarray(im.cam_from_world().matrix(), float)
        c = Camera(view_id(im.name), int(cam.width), int(cam.height), K, M[:, :3], M[:, 3], d)
        views.append(Source(c, Path(im.name)))
    return _unique(views, folder)


def _colmap_camera(c: Camera, cid: int):
    import pycolmap

    fx, fy, s = c.K[0, 0], c.K[1, 1], c.K[0, 1]
    require(abs(s) < 1e-12, c.id, "K[0][1]", "no skew (COLMAP's camera models have none)")
    cx, cy = c.K[0, 2] + 0.5, c.K[1, 2] + 0.5
    k1, k2, p1, p2, k3 = (list(c.dist) + [0.0] * 5)[:5] if c.dist is not None else [0.0] * 5
    if k3:
        model, params = "FULL_OPENCV", [fx, fy, cx, cy, k1, k2, p1, p2, k3, 0, 0, 0]
    elif p1 or p2 or (fx != fy and (k1 or k2)):
        model, params = "OPENCV", [fx, fy, cx, cy, k1, k2, p1, p2]
    elif k2:
        model, params = "RADIAL", [fx, cx, cy, k1, k2]
    elif k1:
        model, params = "SIMPLE_RADIAL", [fx, cx, cy, k1]
    elif fx == fy:
        model, params = "SIMPLE_PINHOLE", [fx, cx, cy]
    else:
        model, params = "PINHOLE", [fx, fy, cx, cy]
    return pycolmap.Camera(model=model, width=c.width, height=c.height, params=params, camera_id=cid)


def write_colmap(cams: list[Camera], names: list[str], folder, binary: bool = False) -> None:
    """Write a COLMAP sparse model (one camera per view, no points) into ``folder`` with pycolmap."""
    import pycolmap

    rec = pycolmap.Reconstruction()
    for i, (c, name) in enumerate(zip(cams, names), start=1):
        rec.add_camera_with_trivial_rig(_colmap_camera(c, i))
        im = pycolmap.Image(name=name, camera_id=i, image_id=i)
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(np.asarray(c.R, float)), np.asarray(c.t, float))
        rec.add_image_with_trivial_frame(im, pose)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (rec.write_binary if binary else rec.write_text)(str(folder))


# ---------------------------------------------------------------- nerfstudio
NERF_INTRINSICS = ("fl_x", "fl_y", "cx", "cy", "w", "h")


def transforms_file(source) -> Path:
    source = Path(source)
    return source / "transforms.json" if source.is_dir() else source


def read_nerfstudio(source, read_json) -> list[Source]:
    """Read a nerfstudio ``transforms.json`` (``read_json``: the project's checked JSON reader)."""
    path = transforms_file(source)
    data = read_json(path)
    require(isinstance(data, dict), path, "(top level)", "an object with frames")
    frames = data.get("frames")
    require(isinstance(frames, list) and bool(frames), path, "frames", "a list of frames")
    model = data.get("camera_model", "OPENCV")
    require(model in ("OPENCV", "PINHOLE"), path, "camera_model", f"OPENCV (a pinhole lens; found {model!r})")
    views = []
    for i, fr in enumerate(frames):
        f = f"frames[{i}]"
        require(isinstance(fr, dict), path, f, "an object with file_path and transform_matrix")

        def num(key, default=None, fr=fr, f=f):
            v = fr.get(key, data.get(key, default))
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)
            require(ok, path, f"{f}.{key}", "a finite number (in the frame or at the top level)")
            return float(v)

        fp = fr.get("file_path")
        require(isinstance(fp, str) and bool(fp), path, f"{f}.file_path", "the image's path")
        img = path.parent / fp
        if not img.suffix and not img.is_file():  # the original NeRF sets name frames without ".png"
            img = img.with_name(img.name + ".png")
        if "w" in fr or "w" in data:
            w, h = num("w"), num("h")
        else:  # the original NeRF sets: the size from the image
            require(img.is_file(), img, f"{f}.file_path", "an image (transforms.json gives no w and h)")
            w, h = (float(x) for x in _size(img))
        require(w == int(w) and h == int(h) and w > 0 and h > 0, path, f"{f}.w", "a positive image size in pixels")
        if "fl_x" in fr or "fl_x" in data or "camera_angle_x" not in data:
            fx = num("fl_x")
        else:  # the original NeRF sets: a horizontal field of view in radians
            fx = 0.5 * w / np.tan(0.5 * num("camera_angle_x"))
        fy = num("fl_y", fx)
        K = _K(fx, fy, num("cx", w / 2) - 0.5, num("cy", h / 2) - 0.5)
        d = _dist(num("k1", 0.0), num("k2", 0.0), num("p1", 0.0), num("p2", 0.0), num("k3", 0.0))
        M = np.asarray(fr.get("transform_matrix"), dtype=object)
        ok = M.shape in ((4, 4), (3, 4)) and all(isinstance(x, (int, float)) for x in M.ravel())
        require(ok, path, f"{f}.transform_matrix", "a 4 x 4 camera-to-world matrix of numbers")
        M = M.astype(float)
        require(np.all(np.isfinite(M)), path, f"{f}.transform_matrix", "finite numbers")
        Rc2w = M[:3, :3] @ GL_AXES  # OpenGL camera axes -> OpenCV's
        ok = np.allclose(Rc2w @ Rc2w.T, np.eye(3), atol=1e-4) and np.linalg.det(Rc2w) > 0
        require(ok, path, f"{f}.transform_matrix", "a rotation in its first three columns (no scale)")
        R = Rc2w.T
        t = -R @ M[:3, 3]
        mp = fr.get("mask_path")
        c = Camera(view_id(fp), int(w), int(h), K, R, t, d)
        views.append(Source(c, img, path.parent / mp if isinstance(mp, str) else None))
    return _unique(views, path)


def nerfstudio_json(cams: list[Camera], files: list[str], masks: list | None = None) -> dict:
    """The ``transforms.json`` of ``cams``: per-frame intrinsics (cameras may differ), OPENCV model."""
    frames = []
    for i, (c, fp) in enumerate(zip(cams, files)):
        k1, k2, p1, p2, k3 = (list(c.dist) + [0.0] * 5)[:5] if c.dist is not None else [0.0] * 5
        require(abs(c.K[0, 1]) < 1e-12, c.id, "K[0][1]", "no skew (transforms.json has none)")
        c2w = np.eye(4)
        c2w[:3, :3] = c.R.T @ GL_AXES  # OpenCV camera axes -> OpenGL's
        c2w[:3, 3] = c.center
        fr = {"file_path": fp, "transform_matrix": c2w.tolist(), "fl_x": float(c.K[0, 0]), "fl_y": float(c.K[1, 1])}
        fr.update({"cx": float(c.K[0, 2] + 0.5), "cy": float(c.K[1, 2] + 0.5), "w": c.width, "h": c.height})
        fr.update({"k1": float(k1), "k2": float(k2), "k3": float(k3), "p1": float(p1), "p2": float(p2)})
        if masks is not None and masks[i] is not None:
            fr["mask_path"] = masks[i]
        frames.append(fr)
    return {"camera_model": "OPENCV", "frames": frames}


# ---------------------------------------------------------------- EasyMocap
def _fs_open(path, mode):
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ if mode == "r" else cv2.FILE_STORAGE_WRITE)
    require(fs.isOpened(), path, "(file)", "an OpenCV FileStorage YAML file")
    return fs


def _fs_names(fs, path) -> list[str]:
    node = fs.getNode("names")
    require(not node.empty() and node.isSeq(), path, "names", "a list of camera names")
    names = []
    for i in range(node.size()):
        n = node.at(i)
        names.append(n.string() if n.isString() else str(int(n.real())))
    return names


def _fs_mat(fs, key, path, shape, required=True):
    node = fs.getNode(key)
    if node.empty():
        require(not required, path, key, f"a {shape[0]} x {shape[1]} matrix")
        return None
    m = node.mat()
    require(m is not None and m.size == shape[0] * shape[1], path, key, f"a {shape[0]} x {shape[1]} matrix")
    m = np.asarray(m, float).reshape(shape)
    require(bool(np.all(np.isfinite(m))), path, key, "finite numbers")
    return m


def easymocap_image(folder: Path, cam: str, frame: str | None) -> Path | None:
    """``folder/<cam>/<frame>.*`` (the first frame in name order when ``frame`` is None)."""
    d = folder / cam
    if not d.is_dir():
        return None
    files = sorted(p for p in d.iterdir() if p.suffix in IMAGE_EXTS)
    if frame is not None:
        files = [p for p in files if p.stem == frame]
    return files[0] if files else None


def read_easymocap(source, images=None, masks=None, frame=None) -> list[Source]:
    """Read EasyMocap's ``intri.yml`` and ``extri.yml`` in ``source`` with ``cv2.FileStorage``;
    each camera's image ``images/<camera>/<frame>.*`` (``frame`` None: the first), masks alike."""
    import cv2

    source = Path(source)
    ip, ep = source / "intri.yml", source / "extri.yml"
    for p in (ip, ep):
        require(p.is_file(), p, "(file)", "EasyMocap's intri.yml and extri.yml")
    fi, fe = _fs_open(ip, "r"), _fs_open(ep, "r")
    names = _fs_names(fi, ip)
    images = Path(images) if images else source / "images"
    masks = Path(masks) if masks else next((source / m for m in ("masks", "mask") if (source / m).is_dir()), None)
    views = []
    for n in names:
        K = _fs_mat(fi, f"K_{n}", ip, (3, 3))
        d = _fs_mat(fi, f"dist_{n}", ip, (1, 5), required=False)
        rv = _fs_mat(fe, f"R_{n}", ep, (3, 1), required=False)
        Rm = _fs_mat(fe, f"Rot_{n}", ep, (3, 3), required=False)
        require(rv is not None or Rm is not None, ep, f"R_{n}", "a rotation vector R_<id> or a matrix Rot_<id>")
        R = cv2.Rodrigues(rv)[0] if rv is not None else Rm
        t = _fs_mat(fe, f"T_{n}", ep, (3, 1)).ravel()
        img = easymocap_image(images, n, frame)
        what = f"an image {n}/{frame}.*" if frame else f"a folder {n}/ with images"
        require(img is not None, images / n, "image", f"{what} (EasyMocap's images/<camera>/<frame>.jpg)")
        w, h = _size(img)
        mk = easymocap_image(masks, n, img.stem) if masks is not None else None
        c = Camera(view_id(n), w, h, K, R, t, None if d is None else _dist(*d.ravel()))
        views.append(Source(c, img, mk, None if rv is None else rv.ravel()))
    fi.release()
    fe.release()
    return _unique(views, ep)


def _size(path: Path) -> tuple[int, int]:
    from avatar_steps.io import image_size

    return image_size(path)


def write_easymocap(cams: list[Camera], folder) -> None:
    """``intri.yml`` and ``extri.yml`` as EasyMocap lays them out (both R_ and Rot_), via cv2.FileStorage."""
    import cv2

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, what in (("intri.yml", "intri"), ("extri.yml", "extri")):
        tmp = folder / f".{name}.tmp"
        fs = _fs_open(tmp, "w")
        fs.startWriteStruct("names", cv2.FileNode_SEQ)
        for c in cams:
            fs.write("", c.id)
        fs.endWriteStruct()
        for c in cams:
            if what == "intri":
                fs.write(f"K_{c.id}", np.asarray(c.K, float))
                d = np.zeros(5) if c.dist is None else (list(c.dist) + [0.0] * 5)[:5]
                fs.write(f"dist_{c.id}", np.asarray(d, float).reshape(1, 5))
            else:
                fs.write(f"R_{c.id}", cv2.Rodrigues(np.asarray(c.R, float))[0])
                fs.write(f"Rot_{c.id}", np.asarray(c.R, float))
                fs.write(f"T_{c.id}", np.asarray(c.t, float).reshape(3, 1))
        fs.release()
        tmp.replace(folder / name)

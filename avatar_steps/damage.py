"""Synthetic datasets damaged on purpose, to calibrate and test the input check (``check``).

Each function edits a copy of a rendered dataset folder (docs/conventions.md) in place and returns a
short description of what it did. The damages are the failures a capture really has: a
segmentation that loses a limb (the limb painted over by the background plate, so that the
segmented mask lacks it), a camera whose orientation is off, a frame that cuts the subject, too
few views. The ground truth in ``gt/`` is kept (cropped with the image where the frame changes),
so the damaged set can still be reconstructed and measured.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import yaml

from avatar_steps import io
from avatar_steps.dataset import Dataset, select_views
from avatar_steps.render import MeshRenderer


def copy_dataset(src, dst) -> Path:
    dst = Path(dst)
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    return dst


def _true_camera(root: Path, view: str):
    p = root / "gt" / "cameras.json"
    return {c.id: c for c in io.read_cameras(p if p.is_file() else root / "cameras.json")}[view]


def _write_like(path: Path, img: np.ndarray) -> None:
    if path.suffix.lower() in (".jpg", ".jpeg"):
        io.write_jpeg(path, img, 95)
    else:
        io.write_png(path, img)


def part_pixels(root, view: str, parts) -> np.ndarray:
    """(H, W) bool: the pixels of view ``view`` where one of the body ``parts`` (names of
    ``body.PARTS``) is the front surface, rendered from the true mesh and part labels of gt/."""
    root = Path(root)
    V, F, _, _ = io.read_mesh(root / "gt" / "mesh.ply")
    info = io.read_json(root / "gt" / "parts.json")
    names = list(info["parts"])
    labels = np.asarray(info["labels"], np.int64)
    cam = _true_camera(root, view)
    r = MeshRenderer(V, F, labels=labels)
    g = r.render(cam, shade=False, need=("label",))
    r.release()
    want = [names.index(p) for p in parts]
    return np.isin(g.label, want) & g.mask


def paint_out_parts(root, view: str, parts=("l_upperarm", "l_forearm", "l_hand"), grow_px: int = 1) -> dict:
    """Paint the body ``parts`` of one view over with that view's background plate, so that the
    segmentation loses them (a missing arm, a missing hand). Returns the pixel count painted."""
    import cv2

    root = Path(root)
    sel = part_pixels(root, view, parts)
    if grow_px:
        sel = cv2.dilate(sel.astype(np.uint8), np.ones((2 * grow_px + 1,) * 2, np.uint8)) > 0
    ds = Dataset(root)
    ip, bp = ds.image_path(view), ds.background_path(view)
    img, plate = io.read_image(ip), io.read_image(bp)
    img[sel] = plate[sel]
    _write_like(ip, img)
    return {"damage": "paint_out", "view": view, "parts": list(parts), "pixels": int(sel.sum())}


def _rotation(axis: str, deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


def rotate_camera(root, view: str, deg: float, axis: str = "y") -> dict:
    """Turn one camera of cameras.json by ``deg`` degrees about its own ``axis`` (camera frame:
    y the image's down axis, so "y" is a pan, "x" a tilt, "z" a roll), its centre kept."""
    root = Path(root)
    p = root / "cameras.json"
    data = json.loads(p.read_text())
    for c in data["views"]:
        if c["id"] == view:
            R, t = np.array(c["R"]), np.array(c["t"])
            centre = -R.T @ t
            R2 = _rotation(axis, deg) @ R
            c["R"] = R2.tolist()
            c["t"] = (-R2 @ centre).tolist()
    p.write_text(json.dumps(data, indent=1))
    return {"damage": "rotate_camera", "view": view, "deg": deg, "axis": axis}


def _crop_view(root: Path, view: str, top: int, bottom: int) -> None:
    """Keep rows top .. bottom - 1 of every image of one view; K's principal point follows."""
    ds = Dataset(root)
    paths = [ds.image_path(view), ds.background_path(view), root / "gt" / "masks" / f"{view}.png"]
    if ds.mask_path(view) is not None:
        paths.append(ds.mask_path(view))
    for path in paths:
        if path is None or not path.is_file():
            continue
        if path.parent.name == "masks":
            m = io.read_mask(path)[top:bottom]
            io.write_mask(path, m)
        else:
            _write_like(path, io.read_image(path)[top:bottom])
    for cp in (root / "cameras.json", root / "gt" / "cameras.json"):
        if not cp.is_file():
            continue
        data = json.loads(cp.read_text())
        for c in data["views"]:
            if c["id"] == view:
                c["K"][1][2] = float(c["K"][1][2]) - top
                c["height"] = int(bottom - top)
        cp.write_text(json.dumps(data, indent=1))


def cut_at(root, view: str, joint: str = "knee", border: str = "bottom") -> dict:
    """Change one view's framing so that its ``border`` (bottom or top) runs through a joint's
    height: the image is cropped at the row where the joint projects (``knee``, ``ankle``, ``shin``
    halfway between them, or ``head`` for the middle of the head), K kept consistent."""
    root = Path(root)
    cam = _true_camera(root, view)
    joints = io.read_json(root / "gt" / "joints.json")["joints"]
    if joint == "head":
        X = 0.5 * (np.asarray(joints["skullbase"]) + np.asarray(joints["head_top"]))
    elif joint == "shin":
        X = 0.25 * sum(np.asarray(joints[f"{s}_{j}"]) for s in "lr" for j in ("knee", "ankle"))
    else:
        X = 0.5 * (np.asarray(joints[f"l_{joint}"]) + np.asarray(joints[f"r_{joint}"]))
    uv, _ = cam.project(X[None])
    row = int(round(uv[0, 1]))
    if border == "bottom":
        _crop_view(root, view, 0, row)
    else:
        _crop_view(root, view, row, cam.height)
    return {"damage": "cut", "view": view, "border": border, "joint": joint, "row": row}


def keep_views(root, count: int) -> dict:
    """Keep ``count`` views taken evenly (dataset.yaml's view list; the cameras stay listed)."""
    root = Path(root)
    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    idx = select_views(len(meta["views"]), count)
    meta["views"] = [meta["views"][i] for i in idx]
    if "turntable" in meta:
        meta["turntable"]["angles_deg"] = [meta["turntable"]["angles_deg"][i] for i in idx]
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    return {"damage": "keep_views", "views": meta["views"]}


def add_object(root, view: str, size_px=(36, 44), color=(60, 50, 40)) -> dict:
    """Paint an object into one view's image that is not in its plate (a bag on the floor against
    the subject's feet): the segmented mask gains a region that no other view sees."""
    root = Path(root)
    ds = Dataset(root)
    m = io.read_mask(root / "gt" / "masks" / f"{view}.png")
    ys, xs = np.nonzero(m)
    bottom = int(ys.max())
    right = int(xs[ys >= bottom - 12].max())  # the outer edge of the feet
    w, h = size_px
    x0, y0 = max(right - 2, 0), max(bottom - h + 1, 0)
    ip = ds.image_path(view)
    img = io.read_image(ip)
    img[y0 : bottom + 1, x0 : x0 + w] = np.asarray(color, np.uint8)
    _write_like(ip, img)
    return {"damage": "add_object", "view": view, "box": [x0, y0, w, h]}

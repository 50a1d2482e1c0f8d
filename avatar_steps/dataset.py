"""The dataset folder: its views, their cameras, view selection and segmentation.

A dataset folder (``docs/conventions.md``) holds ``dataset.yaml``, ``images/``, optionally
``backgrounds/``, ``masks/``, ``cameras.json`` (or a ``turntable`` block in ``dataset.yaml``)
and ``gt/``. This module reads it; the stage functions get arrays and cameras.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from avatar_steps import calibrate, silhouette
from avatar_steps.cameras import Camera
from avatar_steps.errors import InputError, require
from avatar_steps.io import (
    VIEW_ID,
    image_size,
    read_cameras,
    read_image,
    read_json,
    read_mask,
    read_mesh,
    read_yaml,
    validate,
)
from avatar_steps.untrusted import key_text


class Dataset:
    """A dataset folder (docs/conventions.md): ``dataset.yaml``, cameras, images, plates."""

    def __init__(self, root):
        self.root = Path(root)
        require(self.root.is_dir(), self.root, "(folder)", "an existing dataset folder")
        self.meta_path = self.root / "dataset.yaml"
        self.meta = read_yaml(self.meta_path)
        validate(self.meta, "dataset.schema.yaml", self.meta_path)
        self.name = self.meta["name"]
        self.view_ids = list(self.meta["views"])
        for i, v in enumerate(self.view_ids):
            require(
                isinstance(v, str) and bool(VIEW_ID.fullmatch(v)),
                self.meta_path,
                f"views[{i}]",
                "letters, digits, '_' and '-'",
            )
        self._cameras = None

    def cameras(self) -> list[Camera]:
        """The cameras of the listed views, in the order of ``dataset.yaml``; cameras.json is
        read and checked once per Dataset (view sizes, calibration and the stages share it)."""
        if self._cameras is None:
            path = self.root / "cameras.json"
            require(
                path.is_file(), path, "(file)", "cameras.json (a captured set without it needs a calibration first)"
            )
            by_id = {c.id: c for c in read_cameras(path)}
            for v in self.view_ids:
                require(v in by_id, path, "views", f"a camera for view '{v}' listed in dataset.yaml")
            self._cameras = [by_id[v] for v in self.view_ids]
        return list(self._cameras)

    def image_path(self, vid: str) -> Path:
        return _find_image(self.root / "images", vid)

    def background_path(self, vid: str) -> Path | None:
        try:
            return _find_image(self.root / "backgrounds", vid)
        except InputError:
            return None

    def mask_path(self, vid: str) -> Path | None:
        p = self.root / "masks" / f"{vid}.png"
        return p if p.is_file() else None


def _find_image(folder: Path, vid: str) -> Path:
    for ext in (".png", ".jpg", ".jpeg", ".PNG", ".JPG"):
        p = folder / f"{vid}{ext}"
        if p.is_file():
            return p
    raise InputError(folder / f"{vid}.png", "image", f"an image for view '{vid}' (PNG or JPEG)")


def select_views(n_total: int, k: int | None) -> list[int]:
    """Indices of ``k`` views taken evenly from ``n_total`` (all when ``k`` is None)."""
    if k is None or k >= n_total:
        return list(range(n_total))
    if k < 1:
        raise ValueError("at least one view is needed")
    return sorted({int(round(i * n_total / k)) % n_total for i in range(k)})


def view_sizes(dataset: Dataset) -> list[tuple[str, int, int]]:
    """(id, width, height) of every view: from cameras.json, else the turntable block or the image."""
    if (dataset.root / "cameras.json").is_file():
        return [(c.id, c.width, c.height) for c in dataset.cameras()]
    tt = dataset.meta.get("turntable")
    require(
        tt is not None,
        dataset.root / "cameras.json",
        "(file)",
        "cameras.json, or a turntable block in dataset.yaml (docs/conventions.md)",
    )
    require(
        len(tt["angles_deg"]) == len(dataset.view_ids),
        dataset.meta_path,
        "turntable.angles_deg",
        f"one angle per view ({len(dataset.view_ids)} views, {len(tt['angles_deg'])} angles)",
    )
    if "image_size" in tt:
        w, h = tt["image_size"]
    else:  # from the first image's header (it is decoded, and checked, when segmented)
        w, h = image_size(dataset.image_path(dataset.view_ids[0]), field="image")
    return [(v, int(w), int(h)) for v in dataset.view_ids]


def view_stubs(dataset: Dataset) -> list:
    """Every view as an object with ``id``, ``width`` and ``height`` (what segmentation needs)."""
    return [SimpleNamespace(id=v, width=w, height=h) for v, w, h in view_sizes(dataset)]


def segment_params(threshold: float | None = None) -> silhouette.SegmentParams:
    """The background subtraction's parameters, with ``threshold`` (Lab units) when given."""
    p = silhouette.SegmentParams()
    if threshold is not None:
        p = silhouette.SegmentParams(threshold=threshold, lightness_weight=p.lightness_weight)
    return p


def dataset_cameras(dataset: Dataset, masks=None):
    """(cameras, calibration info): cameras.json when the set has it, else the rough turntable
    calibration (which measures the subject in ``masks`` when no focal length is given)."""
    if (dataset.root / "cameras.json").is_file():
        return dataset.cameras(), {"source": "cameras.json"}
    sizes = view_sizes(dataset)
    if masks is None:
        masks = segment_views(dataset, view_stubs(dataset), segment_params())
    _, w, h = sizes[0]
    try:
        cams, info = calibrate.rough_cameras(dataset.meta["turntable"], [v for v, _, _ in sizes], masks, w, h)
    except ValueError as e:
        raise InputError(dataset.meta_path, "turntable", str(e)) from None
    return cams, {"source": "turntable", **info}


def is_grey(image) -> bool:
    """Whether an (H, W, 3) image holds no colour (its three channels equal everywhere)."""
    return bool(np.array_equal(image[..., 0], image[..., 1]) and np.array_equal(image[..., 1], image[..., 2]))


def segment_views(dataset: Dataset, cams, params, images: list | None = None):
    """Silhouettes of the given views: the given masks when present, else background subtraction.

    ``images``: a list that receives each view's decoded image (so it is decoded once). Views
    are decoded and segmented on a few threads (OpenCV's decoding and most of the NumPy work
    release the GIL); errors are raised for the first bad view, as in order."""

    def one(c):
        size = (c.width, c.height)
        mp = dataset.mask_path(c.id)
        img = read_image(dataset.image_path(c.id), size, field="image") if images is not None or mp is None else None
        if mp is not None:
            m = read_mask(mp, size, field="mask")
            src = mp
        else:
            bp = dataset.background_path(c.id)
            require(
                bp is not None,
                dataset.root / "backgrounds" / f"{c.id}.png",
                "background",
                f"a background plate for view '{c.id}' (or a given mask in masks/)",
            )
            plate = read_image(bp, size, field="background")
            require(
                is_grey(img) == is_grey(plate),
                dataset.image_path(c.id),
                "colour",
                f"an image in {'grey' if is_grey(plate) else 'colour'} like its background plate {bp.name} (one is "
                "grey, the other in colour: their difference would lose parts of the subject)",
            )
            m = silhouette.segment(img, plate, params)
            src = dataset.image_path(c.id)
        require(
            bool(m.any()),
            src,
            "silhouette",
            "a subject in view (the silhouette is empty: check the plate or the segment threshold)",
        )
        return img, m

    try:
        workers = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        workers = os.cpu_count() or 1
    workers = max(1, min(4, workers, len(cams)))
    if workers == 1:
        done = [one(c) for c in cams]
    else:
        with ThreadPoolExecutor(workers) as pool:
            done = list(pool.map(one, cams))
    if images is not None:
        images.extend(img for img, _ in done)
    return [m for _, m in done]


def check_ground_truth(ds: Dataset) -> None:
    """Check the dataset's ``gt/`` files that exist, before a command that evaluates against
    them writes anything: ``mesh.ply`` (and ``body.ply``, the body under a clothed subject's
    clothes) a mesh with faces, ``joints.json`` a ``joints`` object of 3-vectors,
    ``cameras.json`` cameras, ``masks/<id>.png`` masks of the views' sizes.
    Raises :class:`InputError` for the first that is unreadable or invalid; absent files are
    fine (a captured set has no truth)."""
    gt = ds.root / "gt"
    if not gt.exists():
        return
    require(gt.is_dir(), gt, "(folder)", "a folder of ground truth (docs/conventions.md)")
    if (gt / "mesh.ply").exists():
        read_mesh(gt / "mesh.ply", field="ground truth")
    if (gt / "body.ply").exists():
        read_mesh(gt / "body.ply", field="ground truth body")
    p = gt / "joints.json"
    if p.exists():
        data = read_json(p)
        joints = data.get("joints") if isinstance(data, dict) else None
        require(isinstance(joints, dict) and joints, p, "joints", "an object of joint name -> [x, y, z]")
        for name, xyz in joints.items():
            ok = isinstance(xyz, list) and len(xyz) == 3
            ok = ok and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in xyz)
            require(ok, p, f"joints.{key_text(name)}", "3 finite numbers [x, y, z]")
    sizes = {}
    if (gt / "cameras.json").exists():
        sizes = {c.id: (c.width, c.height) for c in read_cameras(gt / "cameras.json")}
    if (ds.root / "cameras.json").is_file():
        sizes.update({c.id: (c.width, c.height) for c in ds.cameras()})
    if (gt / "masks").exists():
        for v in ds.view_ids:
            m = gt / "masks" / f"{v}.png"
            if m.exists():
                read_mask(m, sizes.get(v), field="ground truth mask")

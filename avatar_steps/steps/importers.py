"""Commands between this project's dataset folder and other tools' camera files: ``import`` and
``export-cameras`` (COLMAP, nerfstudio's transforms.json, EasyMocap's intri/extri.yml)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import yaml

from avatar_steps import capture, convention, formats, io
from avatar_steps.dataset import Dataset, segment_params, segment_views
from avatar_steps.errors import InputError, require
from avatar_steps.steps import THRESHOLD, bounded, check_output, info

READINGS = ("c2w", "gl", "transpose", "degrees", "pixel_corner", "pixel_centre")  # convention.fix codes


def _find(folder: Path | None, sv: formats.Source) -> Path | None:
    """A view's file in ``folder``: ``<id>.*``, its image's name or file name (or that + ``.png``)."""
    if folder is None:
        return None
    cands = [folder / f"{sv.camera.id}{e}" for e in formats.IMAGE_EXTS]
    if sv.image is not None:
        name = sv.image.name  # COLMAP's masks are <image name>.png
        cands += [folder / sv.image, folder / name, folder / sv.image.with_suffix(".png").name, folder / f"{name}.png"]
    return next((p for p in cands if p.is_file()), None)


def _read(args) -> list[formats.Source]:
    src = Path(args.source)
    if args.format == "colmap":
        views = formats.read_colmap(src)
        model = formats.colmap_model_folder(src)
        default = next(
            (d for d in (src / "images", model.parent / "images", model.parent.parent / "images") if d.is_dir()), None
        )
        images = Path(args.images) if args.images else default
        require(images is not None, src, "--images", "the folder of the images (none found beside the model)")
        for sv in views:
            p = images / sv.image if (images / sv.image).is_file() else _find(images, sv)
            require(p is not None, images / sv.image, "image", f"the image of view '{sv.camera.id}' named in the model")
            sv.image = p
        return views
    if args.format == "nerfstudio":
        views = formats.read_nerfstudio(src, io.read_json)
        for sv in views:
            if args.images:
                p = _find(Path(args.images), sv)
                require(p is not None, Path(args.images) / sv.image.name, "image", f"the image of '{sv.camera.id}'")
                sv.image = p
            require(sv.image.is_file(), sv.image, "file_path", "an image file (relative to transforms.json)")
        return views
    return formats.read_easymocap(src, args.images, args.masks, args.frame)


def _flags(args) -> list[str]:
    return [r for r in READINGS if getattr(args, r)]


def _write_view(tmp: Path, sv: formats.Source, mask: Path | None, plate: Path | None, key) -> str:
    """Copy (or undistort) one view's image, mask and plate into the dataset folder being written."""
    c = sv.camera
    size = (c.width, c.height)
    w, h = io.image_size(sv.image)
    require((w, h) == size, sv.image, "image", f"size {c.width}x{c.height} as its camera (found {w}x{h})")
    dist = capture.has_distortion(c)
    for src, sub in ((sv.image, "images"), (plate, "backgrounds")):
        if src is None:
            continue
        if dist:
            io.write_png(tmp / sub / f"{c.id}.png", capture.undistort(c, io.read_image(src, size, field=sub)))
        else:
            (tmp / sub).mkdir(exist_ok=True)
            io.read_image(src, size, field=sub)  # checked whole before it is copied
            shutil.copyfile(src, tmp / sub / f"{c.id}{src.suffix.lower()}")
    if mask is not None:
        m = capture.read_any_mask(mask, size, key)
        if dist:
            m = capture.undistort(c, m.astype(np.uint8), nearest=True) > 0
        io.write_mask(tmp / "masks" / f"{c.id}.png", m)
    return "mask" if mask is not None else "background plate"


def cmd_import(args) -> None:
    """Read another tool's cameras (and images, masks, plates) into a dataset folder."""
    given = [args.source, args.images, args.masks, args.backgrounds]
    check_output(args.dataset, given, replaces=("dataset.yaml",))
    views = _read(args)
    key = None
    if args.mask_key:
        try:
            key = [int(x) for x in args.mask_key.split(",")]
            assert len(key) == 3 and all(0 <= x <= 255 for x in key)
        except (ValueError, AssertionError):
            raise InputError("(command line)", "--mask-key", "R,G,B: three integers 0..255") from None
    masks_dir = Path(args.masks) if args.masks and args.format != "easymocap" else None
    plates = Path(args.backgrounds) if args.backgrounds else None
    cams = [sv.camera for sv in views]
    rotvecs = [sv.rotvec for sv in views] if all(sv.rotvec is not None for sv in views) else None
    for r in _flags(args):
        require(
            r != "degrees" or rotvecs is not None, args.source, "--degrees", "rotation vectors (EasyMocap's R_<id>)"
        )
        cams = convention.fix(cams, r, rotvecs)
    for sv, c in zip(views, cams):
        sv.camera = c
    out = Path(args.dataset)
    record = {"format": args.format, "source": str(args.source), "readings": _flags(args), "views": {}}
    with io.atomic_path(out) as tmp:
        tmp.mkdir(parents=True)
        for sub in ("images", "masks", "backgrounds"):
            (tmp / sub).mkdir()
        for sv in views:
            mask = sv.mask if sv.mask is not None else _find(masks_dir, sv)
            plate = _find(plates, sv)
            require(
                mask is not None or plate is not None,
                args.source,
                "--masks/--backgrounds",
                f"a mask or a background plate for view '{sv.camera.id}'",
            )
            how = _write_view(tmp, sv, mask, plate, key)
            record["views"][sv.camera.id] = {"image": str(sv.image), "silhouette": how}
            if capture.has_distortion(sv.camera):
                record["views"][sv.camera.id]["undistorted"] = [float(x) for x in sv.camera.dist]
        for sub in ("masks", "backgrounds"):
            if not any((tmp / sub).iterdir()):
                (tmp / sub).rmdir()
        ids = [c.id for c in cams]
        name = args.name or out.name
        notes = f"imported from {args.format} {args.source} by avatar_steps import (see import.json)"
        meta = {"name": name, "kind": "captured", "views": ids, "notes": notes}
        (tmp / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
        stubs = [SimpleNamespace(id=c.id, width=c.width, height=c.height) for c in cams]
        sil = segment_views(Dataset(tmp), stubs, segment_params(args.threshold))
        cams = [capture.pinhole(c) for c in cams]  # the images are undistorted now
        if not args.no_check:
            found = convention.self_check(cams, sil, rotvecs if not _flags(args) else None)
            # Half a pixel hardly changes the avatar (and a real calibration may be off by as
            # much): a warning. The other mistakes leave a useless dataset: refused.
            if found is not None and found.code not in ("poor", "pixel_corner", "pixel_centre"):
                raise InputError(args.source, "cameras", found.message(fmt=args.format).split(": ", 1)[1])
            if found is not None:
                info(f"warning: {found.message(fmt=args.format)}")
                record["self_check"] = found.code
        cams, record["world"] = _world(args, cams, sil)
        io.write_cameras(tmp / "cameras.json", cams)
        io.write_json(tmp / "import.json", record)
    w = record["world"]
    info(f"imported {len(cams)} views from {args.format} into {out}; world: {w['said']}")


def _world(args, cams, sil):
    """The cameras in +Y up, metres, floor at y = 0, and what was given or assumed."""
    said = []
    cams = capture.transform(cams, np.eye(3), args.scale, np.zeros(3))
    said.append(f"scale {args.scale:g} to metres" + (" (given)" if args.scale != 1 else " (assumed: metres)"))
    if args.up == "auto":
        up = capture.up_from_cameras(cams)
        said.append("up " + " ".join(f"{x:+.3f}" for x in up) + " (estimated from the cameras)")
    else:
        up = np.array(capture.AXES[args.up], float)
        said.append(f"up {args.up} (given)")
    cams = capture.transform(cams, capture.rotation_to_y(up), 1.0, np.zeros(3))
    if args.floor == "auto":
        floor = capture.floor_height(cams, sil)
        require(floor is not None, args.source, "--floor", "a floor height (the views carve no hull to find it)")
        said.append(f"floor at {floor:+.4f} m (the lowest point of the silhouettes' hull)")
    else:
        floor = float(args.floor) * args.scale
        said.append(f"floor at {floor:+.4f} m (given)")
    cams = capture.transform(cams, np.eye(3), 1.0, np.array([0.0, -floor, 0.0]))
    world = {"up_source": [float(x) for x in up], "scale": args.scale, "floor_m": floor, "said": "; ".join(said)}
    return cams, world


def floor_value(text: str):
    if text == "auto":
        return text
    return str(bounded(float)(text))


def cmd_export(args) -> None:
    """Write a dataset's cameras in another tool's format (``--images``: its images and masks too)."""
    ds = Dataset(args.dataset)
    # OUT is replaced whole: an existing non-empty folder must be an earlier export.
    check_output(args.out, [args.dataset], replaces=("sparse", "transforms.json", "intri.yml"))
    cams = ds.cameras()
    out = Path(args.out)
    images = [ds.image_path(c.id) for c in cams]
    masks = [ds.mask_path(c.id) for c in cams]
    with io.atomic_path(out) as tmp:
        tmp.mkdir(parents=True)
        if args.format == "colmap":
            formats.write_colmap(cams, [p.name for p in images], tmp / "sparse" / "0", binary=args.binary)
            placed = [tmp / "images" / p.name for p in images]
            mplaced = [tmp / "masks" / p.name if p else None for p in masks]
        elif args.format == "nerfstudio":
            if args.images:
                files = [f"images/{p.name}" for p in images]
                mfiles = [f"masks/{p.name}" if p else None for p in masks]
            else:
                files = [os.path.relpath(p.resolve(), out.resolve()) for p in images]
                mfiles = [os.path.relpath(p.resolve(), out.resolve()) if p else None for p in masks]
            io.write_json(tmp / "transforms.json", formats.nerfstudio_json(cams, files, mfiles))
            placed = [tmp / f for f in files]
            mplaced = [tmp / f if f else None for f in mfiles]
        else:
            formats.write_easymocap(cams, tmp)
            placed = [tmp / "images" / c.id / f"000000{p.suffix}" for c, p in zip(cams, images)]
            mplaced = [tmp / "masks" / c.id / "000000.png" if m else None for c, m in zip(cams, masks)]
        if args.images:
            for src, dst in list(zip(images, placed)) + list(zip(masks, mplaced)):
                if src is not None:
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(src, dst)
    info(f"wrote the {len(cams)} cameras of {ds.name} as {args.format} into {out}")


def add_parser(sub) -> None:
    p = sub.add_parser("import", help="a dataset folder from COLMAP, nerfstudio or EasyMocap cameras and images")
    p.add_argument("format", choices=formats.FORMATS)
    p.add_argument("source", help="COLMAP model or project folder, transforms.json (or its folder), EasyMocap folder")
    p.add_argument("dataset", help="the dataset folder to write")
    p.add_argument("--images", default=None, help="the images' folder (default: the format's own place)")
    p.add_argument("--masks", default=None, help="a folder of masks (0/255, 0/1, alpha, or --mask-key)")
    p.add_argument("--backgrounds", default=None, help="a folder of background plates, <view id>.png")
    p.add_argument("--mask-key", default=None, help="R,G,B: the masks' background colour (colour-keyed masks)")
    p.add_argument("--frame", default=None, help="EasyMocap: the frame to take (default: the first)")
    p.add_argument("--name", default=None, help="the dataset's name (default: the folder's)")
    p.add_argument("--up", choices=("auto", *capture.AXES), default="auto", help="the source's up axis")
    p.add_argument("--floor", type=floor_value, default="auto", help="the floor's height along up (source units)")
    p.add_argument("--scale", type=bounded(float, above=0), default=1.0, help="source units to metres")
    p.add_argument("--threshold", type=THRESHOLD, default=None, help="segmentation threshold (Lab units)")
    p.add_argument("--no-check", action="store_true", help="skip the convention self-check")
    for code in READINGS:
        what, flag = convention.MISTAKES[code]
        p.add_argument(flag, dest=code, action="store_true", help=f"read the cameras as {what.split(' read as')[0]}")
    p.set_defaults(func=cmd_import)

    p = sub.add_parser("export-cameras", help="a dataset's cameras as COLMAP, nerfstudio or EasyMocap files")
    p.add_argument("dataset")
    p.add_argument("format", choices=formats.FORMATS)
    p.add_argument("out")
    p.add_argument("--binary", action="store_true", help="COLMAP: .bin files instead of .txt")
    p.add_argument("--images", action="store_true", help="copy the images (and masks) into the format's layout")
    p.set_defaults(func=cmd_export)

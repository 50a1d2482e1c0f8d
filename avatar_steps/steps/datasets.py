"""Commands of the datasets and silhouettes: render a synthetic set, segment, calibrate."""

from __future__ import annotations

import time
from pathlib import Path

from avatar_steps import calibrate, io, population, synthetic
from avatar_steps import runfolder as rf
from avatar_steps.dataset import Dataset, dataset_cameras, segment_params, segment_views, view_sizes, view_stubs
from avatar_steps.errors import require
from avatar_steps.steps import THRESHOLD, bounded, check_output, info


def cmd_render(args) -> None:
    """Render a synthetic dataset from its spec."""
    spec_path = Path(args.spec)
    check_output(args.out, [spec_path], replaces=("dataset.yaml",))  # the folder is replaced whole
    data = io.read_yaml(spec_path)
    if "population" in data:
        require(args.member is not None, spec_path, "population", "a --member K to render (a population spec)")
        data = population.population_member(data, args.member, spec_path)
    spec = synthetic.parse_spec(data, spec_path, heldout=args.heldout)
    t = time.perf_counter()
    ds = synthetic.render_spec(spec, progress=True)
    synthetic.write_dataset(ds, spec, Path(args.out), spec_path)
    info(f"rendered {len(ds.cameras)} views of {spec.name} into {args.out} in {time.perf_counter() - t:.2f} s")


def cmd_segment(args) -> None:
    """Silhouettes of every view of a dataset: OUT/masks/<id>.png and OUT/segment.json."""
    check_output(args.out, [args.dataset])
    ds = Dataset(args.dataset)
    t = time.perf_counter()
    views = view_stubs(ds)
    masks = segment_views(ds, views, segment_params(args.threshold))
    elapsed = time.perf_counter() - t
    out = Path(args.out)
    rf.write_masks(out / rf.MASKS, views, masks)
    io.write_json(
        out / rf.SEGMENT_INFO,
        {
            "dataset": str(ds.root),
            "timings_s": {"segment": elapsed},
            "views": [v.id for v in views],
            "foreground_px": {v.id: int(m.sum()) for v, m in zip(views, masks)},
        },
    )
    info(f"segmented {len(views)} views of {ds.name} in {elapsed:.2f} s")


def cmd_calibrate(args) -> None:
    """OUT/cameras.json: the dataset's cameras, or the rough turntable calibration; OUT/calibration.json."""
    check_output(args.silhouettes, [args.dataset])
    ds = Dataset(args.dataset)
    seg = Path(args.silhouettes)
    sizes = view_sizes(ds)
    masks = [io.read_mask(rf.mask_path(seg, v), (w, h)) for v, w, h in sizes]
    t = time.perf_counter()
    cams, cal = dataset_cameras(ds, masks)
    cal["elapsed_s"] = time.perf_counter() - t
    truth = ds.root / "gt" / "cameras.json"
    if cal["source"] == "turntable" and truth.is_file():
        by_id = {c.id: c for c in io.read_cameras(truth)}
        pts = None
        if (ds.root / "gt" / "mesh.ply").is_file():
            pts = io.read_mesh(ds.root / "gt" / "mesh.ply")[0][::10]
        cal["error"] = calibrate.calibration_error(cams, [by_id[c.id] for c in cams], pts)
    io.write_cameras(seg / rf.CAMERAS, cams)
    io.write_json(seg / rf.CALIBRATION, cal)
    msg = f"cameras of {ds.name}: {cal['source']}"
    if "focal_px" in cal:
        msg += f", focal {cal['focal_px']:.1f} px ({cal['focal_source']})"
    if "error" in cal:
        msg += (
            f"; against the truth: reprojection {cal['error'].get('reprojection_px_rms_mean', float('nan')):.1f} px rms"
        )
    info(msg)


def add_parser(sub) -> None:
    p = sub.add_parser("render", help="render a synthetic dataset from a spec")
    p.add_argument("spec")
    p.add_argument("out")
    p.add_argument(
        "--heldout",
        action="store_true",
        help="render the views halfway between the spec's own (views no reconstruction sees)",
    )
    p.add_argument("--member", type=bounded(int, 0), default=None, help="the subject of a population spec")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("segment", help="silhouettes of every view by background subtraction")
    p.add_argument("dataset")
    p.add_argument("out")
    p.add_argument("--threshold", type=THRESHOLD, default=None, help="colour difference threshold (Lab units)")
    p.set_defaults(func=cmd_segment)

    p = sub.add_parser("calibrate", help="cameras.json of a dataset: given, or from its turntable block")
    p.add_argument("dataset")
    p.add_argument("silhouettes", help="the segment folder (masks/); cameras.json is written there")
    p.set_defaults(func=cmd_calibrate)

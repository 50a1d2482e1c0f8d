"""Commands that judge the input before any work: the input check and the config check."""

from __future__ import annotations

import time

from avatar_steps import check, io
from avatar_steps.pipeline import check_resolution
from avatar_steps.steps import THRESHOLD, check_output, info, setting


def cmd_check(args) -> None:
    """Is the input set good enough to reconstruct? Prints the verdict and its reasons (one line
    each), writes them as JSON (--out); exit status 3 when unusable (0 with --no-fail)."""
    check_resolution(args.resolution)
    if args.out:
        check_output(args.out, [args.dataset], kind="file")
    t = time.perf_counter()
    res = check.check_folder(args.dataset, args.views, args.resolution, args.margin, args.threshold)
    res.summary["elapsed_s"] = time.perf_counter() - t
    if args.out:
        io.write_json(args.out, {"dataset": str(args.dataset), **res.to_json()})
    print("\n".join(res.lines()), flush=True)
    if res.verdict == "unusable" and not args.no_fail:
        raise SystemExit(3)


def cmd_validate_config(args) -> None:
    """Check a workflow config against workflow/schemas/config.schema.yaml."""
    data = io.read_yaml(args.config)
    io.validate(data, "config.schema.yaml", args.config)
    info(f"{args.config}: valid")


def add_parser(sub) -> None:
    p = sub.add_parser("check", help="the input check: good, doubtful or unusable, with the reasons")
    p.add_argument("dataset")
    p.add_argument("--views", type=setting("views"), default=None, help="check K views taken evenly (default: all)")
    p.add_argument("--out", default=None, help="write the verdict, reasons and per-view numbers as JSON")
    p.add_argument(
        "--resolution",
        type=setting("resolution"),
        default=check.CHECK_RESOLUTION,
        help="voxels of the check's hulls along the longest side",
    )
    p.add_argument(
        "--margin",
        type=setting("margin"),
        default=0,
        help="grow the silhouettes by N pixels before carving, as the hull stage does for a rough calibration",
    )
    p.add_argument("--threshold", type=THRESHOLD, default=None, help="segmentation threshold (Lab units)")
    p.add_argument("--no-fail", action="store_true", help="exit 0 even when the set is unusable (workflows)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("validate-config", help="check a workflow config against its schema")
    p.add_argument("config")
    p.set_defaults(func=cmd_validate_config)

"""Calibrate the input check (avatar_steps/check.py) on synthetic sets damaged on purpose.

Renders the shipped specs (datasets_synthetic/*.yaml) and copies of them damaged by
avatar_steps.damage (a limb painted over by the background plate in one view, a camera turned by
0.5 to 5 degrees, a frame that cuts the subject at the knees, shins, ankles or head, an object in
one shot, two or three views only) plus poses the pose stage finds hard (the shipped lean,
sit_on_air and arms_crossed specs; wolf with its arms hanging against the torso), then for every set runs

- the check (``check_folder``, as ``python -m avatar_steps check``), and
- the reconstruction, ``python -m avatar_steps reconstruct DATASET RUN --resolution R --method M``
  (in process): masks, hull, skeleton, aligned reference, the avatar (``--method fit``, the
  default, or ``paper``), colour, glTF and metrics.json against gt/, whose ``surface_mean_m``
  (the symmetric mean surface distance, Open3D) is the error predicted, and ``mpjpe_m``. A run a
  stage refuses counts as failed;

and writes benchmarks/out/check_calibration.csv with a printed confusion summary: how well the
verdict predicts a bad reconstruction (a surface error over 25 mm, or a refused run).

    .venv/bin/python workflow/scripts/calibrate_check.py [--method fit|paper] [--work DIR] [--out CSV]
        [--only NAME ...]

About 10 minutes on two cores with the fit method (38 sets, each ~2 s of check and ~12 s of
reconstruction), 6 with the paper's.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io as _io
import sys
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from avatar_steps import check, cli, damage, io, synthetic  # noqa: E402
from avatar_steps.dataset import Dataset  # noqa: E402

BAD_MM = 25.0  # the criterion: a mean surface error over 25 mm
BAD_MPJPE_CM = 10.0  # a second reading: a skeleton too wrong to animate (joints 10 cm off on average)
SPECS = REPO / "datasets_synthetic"
POSES = ["arms_raised", "arms_forward", "legs_apart", "step", "turned_torso", "turned_away"]
HARD_POSES = ["lean", "sit_on_air", "arms_crossed"]  # issue 9, item 2


def _wolf_variant(name, pose, count=8):
    s = yaml.safe_load((SPECS / "wolf.yaml").read_text())
    s["name"] = name
    s["subject"]["pose"] = pose
    s["cameras"]["count"] = count
    return s


ARMS_DOWN = {"upperarm01.L": [0, 0, -38], "upperarm01.R": [0, 0, 38]}

# name: (source, damage or None, check/reconstruct views, resolution, margin, what it is)
# source: a spec name in datasets_synthetic/, or ("variant", spec dict)
CASES = {
    "wolf": ("wolf", None, None, 128, 0, "shipped"),
    **{p: (p, None, None, 128, 0, "shipped") for p in POSES},
    **{p: (p, None, None, 128, 0, "shipped, hard pose") for p in HARD_POSES},
    "roberto": ("roberto", None, None, 64, 2, "shipped, captured-style (paper: 64^3, margin 2)"),
    "miki": ("miki", None, None, 128, 1, "shipped, captured-style (paper: 128^3, margin 1)"),
    "wolf_v4": ("wolf", None, 4, 64, 0, "4 views at 90 degrees"),
    "wolf_v3": ("wolf", None, 3, 64, 0, "3 views"),
    "wolf_two_views": ("wolf", lambda d: damage.keep_views(d, 2), None, 64, 0, "2 views"),
    "wolf_arm": (
        "wolf",
        lambda d: damage.paint_out_parts(d, "view_00"),
        None,
        128,
        0,
        "left arm painted out of view_00",
    ),
    "step_arm": (
        "step",
        lambda d: damage.paint_out_parts(d, "view_01", ("r_upperarm", "r_forearm", "r_hand")),
        None,
        128,
        0,
        "right arm painted out of view_01",
    ),
    "wolf_hand": (
        "wolf",
        lambda d: damage.paint_out_parts(d, "view_00", ("l_hand",)),
        None,
        128,
        0,
        "left hand painted out of view_00",
    ),
    "roberto_arm": (
        "roberto",
        lambda d: damage.paint_out_parts(d, "view_00"),
        None,
        64,
        2,
        "left arm painted out of view_00",
    ),
    "wolf_object": (
        "wolf",
        lambda d: damage.add_object(d, "view_03"),
        None,
        128,
        0,
        "an object at the feet in view_03 only",
    ),
    "wolf_rot5_pan": (
        "wolf",
        lambda d: damage.rotate_camera(d, "view_02", 5.0, "y"),
        None,
        128,
        0,
        "view_02 panned 5 deg",
    ),
    "wolf_rot5_tilt": (
        "wolf",
        lambda d: damage.rotate_camera(d, "view_02", 5.0, "x"),
        None,
        128,
        0,
        "view_02 tilted 5 deg",
    ),
    "wolf_rot5_roll": (
        "wolf",
        lambda d: damage.rotate_camera(d, "view_02", 5.0, "z"),
        None,
        128,
        0,
        "view_02 rolled 5 deg",
    ),
    "wolf_rot2": ("wolf", lambda d: damage.rotate_camera(d, "view_02", 2.0, "y"), None, 128, 0, "view_02 panned 2 deg"),
    "wolf_rot2_tilt": (
        "wolf",
        lambda d: damage.rotate_camera(d, "view_02", 2.0, "x"),
        None,
        128,
        0,
        "view_02 tilted 2 deg",
    ),
    "wolf_rot1.5": (
        "wolf",
        lambda d: damage.rotate_camera(d, "view_02", 1.5, "y"),
        None,
        128,
        0,
        "view_02 panned 1.5 deg",
    ),
    "wolf_rot1_tilt": (
        "wolf",
        lambda d: damage.rotate_camera(d, "view_02", 1.0, "x"),
        None,
        128,
        0,
        "view_02 tilted 1 deg",
    ),
    "arms_raised_rot1.5": (
        "arms_raised",
        lambda d: damage.rotate_camera(d, "view_03", 1.5, "y"),
        None,
        128,
        0,
        "view_03 panned 1.5 deg",
    ),
    "step_rot3_roll": (
        "step",
        lambda d: damage.rotate_camera(d, "view_06", 3.0, "z"),
        None,
        128,
        0,
        "view_06 rolled 3 deg",
    ),
    "wolf_rot1": ("wolf", lambda d: damage.rotate_camera(d, "view_02", 1.0, "y"), None, 128, 0, "view_02 panned 1 deg"),
    "wolf_rot0.5": (
        "wolf",
        lambda d: damage.rotate_camera(d, "view_02", 0.5, "y"),
        None,
        128,
        0,
        "view_02 panned 0.5 deg",
    ),
    "turned_away_rot1_roll": (
        "turned_away",
        lambda d: damage.rotate_camera(d, "view_05", 1.0, "z"),
        None,
        128,
        0,
        "view_05 rolled 1 deg",
    ),
    "wolf_cut_knees": ("wolf", lambda d: damage.cut_at(d, "view_00", "knee"), None, 128, 0, "view_00 cut at the knees"),
    "wolf_cut_ankles": (
        "wolf",
        lambda d: damage.cut_at(d, "view_00", "ankle"),
        None,
        128,
        0,
        "view_00 cut at the ankles",
    ),
    "wolf_cut_shins": ("wolf", lambda d: damage.cut_at(d, "view_00", "shin"), None, 128, 0, "view_00 cut at the shins"),
    "wolf_cut_head": (
        "wolf",
        lambda d: damage.cut_at(d, "view_00", "head", "top"),
        None,
        128,
        0,
        "view_00 cut through the head",
    ),
    "wolf_arms_down": (
        ("variant", _wolf_variant("wolf_arms_down", ARMS_DOWN)),
        None,
        None,
        128,
        0,
        "wolf, arms hanging against the torso",
    ),
    "wolf_arms_down_v4": (
        ("variant", _wolf_variant("wolf_arms_down", ARMS_DOWN)),
        None,
        4,
        128,
        0,
        "wolf, arms against the torso, 4 views",
    ),
}


def render(source, work: Path) -> Path:
    """The source spec rendered once into work/clean/NAME."""
    if isinstance(source, tuple):
        data = source[1]
        name, path = data["name"], work / "clean" / f"{data['name']}.yaml"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump(data, sort_keys=False))
    else:
        name, path = source, SPECS / f"{source}.yaml"
        data = yaml.safe_load(path.read_text())
    out = work / "clean" / name
    if not (out / "dataset.yaml").is_file():
        spec = synthetic.parse_spec(data, path)
        synthetic.write_dataset(synthetic.render_spec(spec), spec, out, path)
    return out


def _quiet(argv) -> tuple[int, str]:
    err = _io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            rc = cli.main(argv)
        except Exception as e:  # a crash is a failed run too, recorded
            return 1, f"{type(e).__name__}: {e}"
    lines = [ln for ln in err.getvalue().splitlines() if ln.startswith("error:")]
    return rc, lines[-1][len("error: ") :] if lines else ""


def reconstruct(ds: Path, run: Path, views, resolution, margin, method) -> dict:
    """``reconstruct`` (the whole pipeline in one process) and its metrics.json against gt/."""
    t = time.perf_counter()
    argv = ["reconstruct", str(ds), str(run), "--resolution", str(resolution), "--method", method]
    if views:
        argv += ["--views", str(views)]
    if margin:
        argv += ["--margin", str(margin)]
    rc, msg = _quiet(argv)
    out = {"failed_stage": "reconstruct", "failed": msg or f"exit status {rc}"} if rc != 0 else {}
    m = io.read_json(run / "metrics.json") if rc == 0 and (run / "metrics.json").is_file() else {}
    out["hull_iou"] = m.get("hull_iou")
    out["mpjpe_cm"] = None if m.get("mpjpe_m") is None else 100 * m["mpjpe_m"]
    if m.get("surface_mean_m") is not None:
        out.update({"surface_mean_mm": 1000 * m["surface_mean_m"], "surface_p95_mm": 1000 * m["surface_p95_m"]})
    elif rc == 0:
        out.update({"failed_stage": "evaluate", "failed": "no surface_mean_m in metrics.json"})
    out["reconstruct_s"] = time.perf_counter() - t
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default=str(REPO / "results" / "check_calibration"), help="datasets and runs")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "out" / "check_calibration.csv"))
    ap.add_argument("--only", nargs="*", default=None, help="run only these cases")
    ap.add_argument("--method", choices=["fit", "paper"], default="fit", help="reconstruct's avatar method")
    args = ap.parse_args(argv)
    work = Path(args.work)
    rows = []
    names = args.only or list(CASES)
    for name in names:
        source, dmg, views, res, margin, what = CASES[name]
        clean = render(source, work)
        ds = clean
        detail = ""
        if dmg is not None:
            ds = damage.copy_dataset(clean, work / "damaged" / name)
            detail = str(dmg(ds))
        t = time.perf_counter()
        r = check.check_folder(ds, views, margin_px=margin)
        t_check = time.perf_counter() - t
        rec = reconstruct(ds, work / "runs" / args.method / name, views, res, margin, args.method)
        main_reason = next((x for x in r.reasons if x.severity == r.verdict), None)
        bad = "failed" in rec or rec.get("surface_mean_mm", 0) > BAD_MM
        bad_pose = bad or (rec.get("mpjpe_cm") or 0) > BAD_MPJPE_CM
        row = {
            "case": name,
            "what": what,
            "method": args.method,
            "views": views or len(Dataset(ds).view_ids),
            "resolution": res,
            "margin_px": margin,
            "verdict": r.verdict,
            "reasons": ";".join(f"{x.severity}:{x.code}" + (f"@{x.view}" if x.view else "") for x in r.reasons),
            "main_value": None if main_reason is None else main_reason.value,
            "uncovered_max": r.summary.get("uncovered_max"),
            "culprit": r.summary.get("culprit"),
            "check_s": t_check,
            "failed": rec.get("failed", ""),
            "failed_stage": rec.get("failed_stage", ""),
            "hull_iou": rec.get("hull_iou"),
            "mpjpe_cm": rec.get("mpjpe_cm"),
            "surface_mean_mm": rec.get("surface_mean_mm"),
            "surface_p95_mm": rec.get("surface_p95_mm"),
            "bad": bad,
            "bad_or_pose": bad_pose,
            "reconstruct_s": rec["reconstruct_s"],
            "damage": detail,
        }
        rows.append(row)
        err = (
            "failed (" + row["failed_stage"] + ")"
            if row["failed"]
            else f"{row['surface_mean_mm']:.1f} mm, {row['mpjpe_cm']:.1f} cm"
        )
        print(f"{name:24s} {r.verdict:9s} {err:22s} {row['reasons']}", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    print(f"\n{len(rows)} sets -> {out}")
    print(summary(rows, "bad", f"surface error > {BAD_MM:.0f} mm or refused"))
    print(summary(rows, "bad_or_pose", f"... or MPJPE > {BAD_MPJPE_CM:.0f} cm"))
    return 0


def summary(rows, key="bad", label="bad") -> str:
    """Verdict against outcome (``key``: surface error over 25 mm or a refused run), and the two
    readings of the verdict as a prediction of a bad outcome: 'unusable', and 'not good'."""
    lines = [f"\nverdict     | fine | {label}", "---|---|---"]
    for v in check.VERDICTS:
        ok = sum(1 for r in rows if r["verdict"] == v and not r[key])
        bad = sum(1 for r in rows if r["verdict"] == v and r[key])
        lines.append(f"{v:11s} | {ok} | {bad}")
    for label, flagged in (("unusable", {"unusable"}), ("not good", {"unusable", "doubtful"})):
        tp = sum(1 for r in rows if r["verdict"] in flagged and r[key])
        fp = sum(1 for r in rows if r["verdict"] in flagged and not r[key])
        fn = sum(1 for r in rows if r["verdict"] not in flagged and r[key])
        tn = sum(1 for r in rows if r["verdict"] not in flagged and not r[key])
        prec = tp / (tp + fp) if tp + fp else float("nan")
        rec = tp / (tp + fn) if tp + fn else float("nan")
        lines.append(
            f"predict bad = {label}: TP {tp}, FP {fp}, FN {fn}, TN {tn}; precision {prec:.2f}, recall {rec:.2f}, "
            f"accuracy {(tp + tn) / max(len(rows), 1):.2f}"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())

"""Command line: ``python -m avatar_steps SUBCOMMAND``; one subcommand per stage.

Every subcommand reads and validates all of its input before it writes
anything, writes each output atomically, and reports bad input as one line on
stderr (file, field, expectation) with exit status 2 (``docs/conventions.md``).
The subcommands live in :mod:`avatar_steps.steps`, one module per rule group.
"""

from __future__ import annotations

import argparse
import contextlib
import io as _io
import sys
import warnings
from pathlib import Path

from avatar_steps import io
from avatar_steps import runfolder as rf
from avatar_steps.errors import InputError
from avatar_steps.steps import check, color, datasets, evaluate, hull, info, pose, reconstruct, reference, reshape

# In the order of the pipeline (the order of ``--help``).
STEP_MODULES = (datasets, hull, pose, reference, reshape, color, evaluate, reconstruct, check)


def cmd_guard(args) -> None:
    """Run a stage of one run, but let a refusal stop only that run (sweeps, keep_failed).

    When the run already failed (RUN/FAILED.json), or the stage refuses its input, the stage's
    outputs are stood in for (JSON files say {"failed": ...}, folders hold a FAILED.json, other
    files are empty) and the command succeeds; the first refusal is kept in RUN/FAILED.json.
    """
    run = Path(args.run)
    marker = run / rf.FAILED
    cmd = list(args.command)
    if cmd and cmd[0] == "--":
        cmd = cmd[1:]
    if marker.is_file():
        msg = io.read_json(marker).get("error", "an earlier stage failed")
        info(f"skipped: {msg}")
    else:
        err = _io.StringIO()
        with contextlib.redirect_stderr(err):
            rc = main(cmd)
        sys.stderr.write(err.getvalue())
        if rc == 0:
            return
        lines = [line for line in err.getvalue().strip().splitlines() if line.startswith("error:")]
        msg = lines[-1][len("error: ") :] if lines else f"{cmd[0]} failed"
        io.write_json(marker, {"stage": cmd[0], "error": msg})
    for o in args.outputs:
        p = Path(o)
        if p.exists():
            continue
        if p.suffix == ".json":
            io.write_json(p, {"failed": msg})
        elif p.suffix == "":
            p.mkdir(parents=True, exist_ok=True)
            io.write_json(p / rf.FAILED, {"failed": msg})
        else:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(b"")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (each step module adds its own)."""
    ap = argparse.ArgumentParser(prog="python -m avatar_steps", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    for module in STEP_MODULES:
        module.add_parser(sub)
    p = sub.add_parser("guard", help="run a stage so that a refusal stops only its run (sweeps)")
    p.add_argument("--run", required=True)
    p.add_argument("--outputs", nargs="*", default=[])
    p.add_argument("command", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_guard)
    return ap


def main(argv=None) -> int:
    # Library warnings (a glTF reader's, a deprecation) would break the one-line error contract.
    warnings.filterwarnings("ignore")
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0

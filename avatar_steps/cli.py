"""Command line: ``python -m avatar_steps SUBCOMMAND``; one subcommand per stage.

Every subcommand reads and validates all of its input before it writes
anything, writes each output atomically, and reports bad input as one line on
stderr (file, field, expectation) with exit status 2 (``docs/conventions.md``); so are a bad
command line, a failed write (disk full, read-only) and a lack of memory. A bug is one line
and status 70 (its traceback with ``--debug``); Ctrl-C is ``interrupted`` and status 130.
The subcommands live in :mod:`avatar_steps.steps`, one module per rule group.
"""

from __future__ import annotations

import argparse
import errno
import importlib.util
import re
import shutil
import sys
import time
import traceback
import warnings
from pathlib import Path

from avatar_steps import __version__, interrupts, io
from avatar_steps import runfolder as rf
from avatar_steps.errors import InputError
from avatar_steps.steps import (
    check,
    color,
    datasets,
    evaluate,
    hull,
    importers,
    info,
    pose,
    reconstruct,
    reference,
    reshape,
)

# In the order of the pipeline (the order of ``--help``).
STEP_MODULES = (datasets, importers, hull, pose, reference, reshape, color, evaluate, reconstruct, check)


def cmd_guard(args) -> None:
    """Run a stage of one run, but let a refusal stop only that run (sweeps, keep_failed).

    When the run already failed (RUN/FAILED.json), or the stage refuses its input, the stage's
    outputs are stood in for (JSON files say {"failed": ...}, folders hold a FAILED.json, other
    files are empty) and the command succeeds; the first refusal is kept in RUN/FAILED.json.
    Only a refusal (bad input) is turned into a stand-in: any other failure fails the job.
    """
    cmd = list(args.command)
    if cmd and cmd[0] == "--":
        cmd = cmd[1:]
    guarded(Path(args.run), cmd, args.outputs)


def guarded(run: Path, cmd: list, outputs=()) -> None:
    """Run the stage ``cmd`` (a subcommand's argv, or a workflow script's path and argv) in this
    process as ``guard`` does: a refusal, or one earlier in the run, stands in for ``outputs``."""
    marker = run / rf.FAILED
    if cmd[:1] == ["hull"] and marker.is_file():  # the hull starts the run again: a stale refusal
        marker.unlink()
    if marker.is_file():
        msg = io.read_json(marker).get("error", "an earlier stage failed")
        info(f"skipped: {msg}")
    else:
        try:
            run_stage(cmd)
            return
        except InputError as e:
            print(f"error: {e}", file=sys.stderr)
            msg = str(e)
        io.write_json(marker, {"stage": cmd[0], "error": msg})
    for o in outputs:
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


def run_stage(cmd: list) -> None:
    """A subcommand's argv, or a workflow script (``PATH.py ARGS``: its ``main(argv)``)."""
    if not cmd[0].endswith(".py"):
        stage = build_parser().parse_args(cmd)
        stage.func(stage)
        return
    spec = importlib.util.spec_from_file_location(Path(cmd[0]).stem, cmd[0])
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    rc = script.main(cmd[1:])
    if rc:
        raise RuntimeError(f"{cmd[0]} ended with status {rc}")


STAGE_SEPARATOR, OUTPUTS_MARK = "::", "@@"


def cmd_batch(args) -> None:
    """A run's stages one after another in one process (the workflow's fused job, ``fuse``):
    the imports, the model data and the GL context are paid once instead of once a stage.

    STAGES is each stage's command line (as its rule runs it), separated by ``::``. A stage
    that ends in ``@@`` and its outputs is run as ``guard`` runs it (keep_failed): a refusal
    stands in for those outputs and lets the later stages stand in for theirs; any other stage
    that fails stops the batch, with the failure's one line."""
    words, stages = list(args.stages), []
    if words and words[0] == "--":
        words = words[1:]
    while words:
        n = words.index(STAGE_SEPARATOR) if STAGE_SEPARATOR in words else len(words)
        stage, words = words[:n], words[n + 1 :]
        m = stage.index(OUTPUTS_MARK) if OUTPUTS_MARK in stage else len(stage)
        if stage[:m]:
            stages.append((stage[:m], stage[m + 1 :] if m < len(stage) else None))
    for cmd, outputs in stages:
        t = time.perf_counter()
        if outputs is None:
            run_stage(cmd)
        else:
            guarded(Path(args.run), cmd, outputs)
        info(f"stage {Path(cmd[0]).stem}: {time.perf_counter() - t:.2f} s")


class Parser(argparse.ArgumentParser):
    """argparse, with a bad command line as the contract's one line (``--help`` as argparse's)."""

    def error(self, message):
        m = re.match(r"argument (\S+?)(?:/\S+)?: (.*)", message, re.S)
        field, text = (m[1], m[2]) if m else ("(arguments)", message)
        self.exit(2, f"error: (command line): {field}: {' '.join(text.split())}\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every subcommand (each step module adds its own)."""
    ap = Parser(prog="python -m avatar_steps", description=__doc__.splitlines()[0])
    ap.add_argument("--debug", action="store_true", help="print the traceback of a failure (for a bug report)")
    ap.add_argument("--version", action="version", version=f"avatar_steps {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    for module in STEP_MODULES:
        module.add_parser(sub)
    p = sub.add_parser("guard", help="run a stage so that a refusal stops only its run (sweeps)")
    p.add_argument("--run", required=True)
    p.add_argument("--outputs", nargs="*", default=[])
    p.add_argument("command", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_guard)
    p = sub.add_parser("batch", help="run a run's stages in one process (the workflow's fused job)")
    p.add_argument("--run", required=True)
    p.add_argument("stages", nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_batch)
    return ap


# What a failed write says, by errno: the expectation the file system did not meet.
WRITE_ERRORS = {
    errno.ENOSPC: "free space on its disk",
    errno.EDQUOT: "free space in the disk quota",
    errno.EFBIG: "a file size the file system allows",
    errno.EROFS: "a writable file system",
    errno.EACCES: "permission to write",
    errno.EPERM: "permission to write",
}


def os_error_line(e: OSError, output=None) -> str:
    """``PATH: (write): EXPECTED (the system's message)`` of a failed write (or read); PATH is
    the file when the error names it, else the command's output."""
    where = Path(e.filename if e.filename is not None else output or "(output)")
    found, code = e.strerror or str(e), e.errno
    if code is None:  # OpenCV's writers say only that they could not: a full disk, most often
        near = next((p for p in (where, *where.parents) if p.is_dir()), None)
        if near is not None and shutil.disk_usage(near).free < 2**16:
            code = errno.ENOSPC
    if code in WRITE_ERRORS:
        return f"{where}: (write): {WRITE_ERRORS[code]} ({found})"
    return f"{where}: (file): a file that can be read and written ({found})"


def _stopped(kind) -> int:
    terminated = issubclass(kind, interrupts.Terminated)
    print("terminated" if terminated else "interrupted", file=sys.stderr)
    return 143 if terminated else 130


def main(argv=None) -> int:
    # Library warnings (a glTF reader's, a deprecation) would break the one-line error contract.
    warnings.filterwarnings("ignore")
    args = build_parser().parse_args(argv)
    with interrupts.handled():
        try:
            args.func(args)
        except KeyboardInterrupt as e:  # Ctrl-C: temporary files and folders are gone (their finally)
            return _stopped(type(e))
        except Exception as e:
            if interrupts.pending():  # a library swallowed the interrupt, then failed for want of what it stopped
                return _stopped(interrupts.pending())
            if args.debug:
                traceback.print_exc()
            if isinstance(e, InputError):
                line, rc = str(e), 2
            elif isinstance(e, OSError):
                output = next((getattr(args, k) for k in ("out", "run", "silhouettes") if getattr(args, k, None)), None)
                line, rc = os_error_line(e, output), 2
            elif isinstance(e, MemoryError):
                line, rc = "(memory): (run): more free memory (try a lower --resolution or fewer --views)", 2
            else:
                what = " ".join(str(e).split())
                line, rc = (
                    f"internal error (a bug): {type(e).__name__}: {what}; rerun with --debug for the traceback",
                    70,
                )
            print(f"error: {line}", file=sys.stderr)
            return rc
        if interrupts.pending():  # swallowed where nothing was written after it (check() raises at a write)
            return _stopped(interrupts.pending())
    return 0

"""The workflow's commands, one module per rule group (``workflow/rules/<group>.smk``).

Each module has ``cmd_*`` functions (read the inputs, call the stage functions of
:mod:`avatar_steps.pipeline` and the stage modules, write the outputs through
:mod:`avatar_steps.runfolder`) and an ``add_parser(sub)`` that registers its subcommands.
Shared here: the range-checked option types (:func:`bounded`) and the check of where a
command writes (:func:`check_output`).
"""

import argparse
import dataclasses
import math
import os
import sys
from pathlib import Path

from avatar_steps.errors import InputError, require
from avatar_steps.pipeline import RANGES, Options, check_resolution


def info(msg: str) -> None:
    """Progress and results go to stderr (stdout stays free for check's verdict)."""
    print(msg, file=sys.stderr)


# ---------------------------------------------------------------- numeric options
def bounded(kind, lo=None, hi=None, above=None):
    """An argparse ``type=``: a finite ``kind`` (int or float) in lo..hi (or > above).

    A value out of range, NaN or infinite becomes argparse's error, one line
    (``error: (command line): --views: an integer of at least 1 (got 0)``)."""
    noun = "an integer" if kind is int else "a finite number"
    num = lambda x: str(x) if kind is int else f"{x:g}"
    if above is not None:
        want = f"{noun} above {num(above)}" + (f" and at most {num(hi)}" if hi is not None else "")
    elif lo is not None and hi is not None:
        want = f"{noun} from {num(lo)} to {num(hi)}"
    elif lo is not None:
        want = f"{noun} of at least {num(lo)}"
    else:
        want = noun

    def parse(text: str):
        try:
            x = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{want} (got {text!r})") from None
        ok = math.isfinite(x) and (lo is None or x >= lo) and (hi is None or x <= hi)
        if not ok or (above is not None and not x > above):
            raise argparse.ArgumentTypeError(f"{want} (got {text})")
        return x

    parse.__name__ = kind.__name__  # argparse names the type in its own messages
    return parse


def resolution(text: str) -> int:
    """``--resolution``: 8..1024 voxels, refused with the memory the hull would need."""
    n = bounded(int)(text)
    try:
        check_resolution(n)
    except InputError as e:
        raise argparse.ArgumentTypeError(e.expected) from None
    return n


def setting(name: str):
    """The ``type=`` of the flag of the Options field ``name``: its range (``pipeline.RANGES``)."""
    return resolution if name == "resolution" else bounded(int, *RANGES[name])


THRESHOLD = bounded(float, above=0)  # --threshold, Lab units
DEGREES = bounded(float, -180, 180)  # animate's --arms and --knee


# ---------------------------------------------------------------- where a command writes
def _inside(a: Path, b: Path) -> bool:
    """Is ``a`` the same as ``b`` or inside it (both resolved)?"""
    return a == b or b in a.parents


def check_output(out, inputs=(), kind: str = "folder", sibling: bool = False, replaces=None) -> None:
    """Refuse, before any work, an output that would write over an input or cannot be written.

    ``out`` is a folder (``kind="folder"``) or a file (``"file"``); ``inputs`` the dataset
    folders (or files) the command reads: ``out`` may be none of them, lie inside one, or hold
    one. An existing ``out`` of the other kind is refused; so is a place where a probe file
    cannot be created and removed (the nearest existing folder: ``out`` itself, or for a file
    or a folder written beside itself (``sibling``) its parent). ``replaces``: the names of which
    an existing non-empty folder ``out`` must hold one, as it is replaced whole.
    """
    path = Path(out)
    where = Path(os.path.realpath(path))
    for given in inputs:
        if given is None:
            continue
        src = Path(os.path.realpath(given))
        what = "the input folder" if src.is_dir() else "the input file"
        require(where != src, out, "(output)", f"a place apart from {what} {given} (it is the input itself)")
        require(not _inside(where, src), out, "(output)", f"a place outside {what} {given} (found inside it)")
        require(
            not _inside(src, where), out, "(output)", f"a place that does not hold {what} {given} (found holding it)"
        )
    if kind == "folder":
        require(not path.is_file(), out, "(folder)", "a folder to write into (found an existing file)")
    else:
        require(not path.is_dir(), out, "(file)", "a file to write (found an existing folder)")
    if replaces and path.is_dir() and any(path.iterdir()):
        require(
            any((path / name).exists() for name in replaces),
            out,
            "(folder)",
            f"a new or empty folder, or an earlier one to replace whole (holding one of {', '.join(replaces)})",
        )
    probe_dir = path if kind == "folder" and not sibling else path.parent
    while not probe_dir.exists() and probe_dir != probe_dir.parent:
        probe_dir = probe_dir.parent
    require(probe_dir.is_dir(), out, "(folder)", f"a path below a folder ({probe_dir} is a file)")
    probe = probe_dir / f".avatar_steps-probe-{os.getpid()}"
    try:
        os.close(os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
        os.unlink(probe)
    except FileExistsError:  # left by a process of the same id that was killed: the place is writable
        pass
    except OSError as e:
        raise InputError(out, "(write)", f"a writable place ({probe_dir}: {e.strerror})") from None


# ---------------------------------------------------------------- settings
def parse_shape(text: str | None):
    """``--shape``: six comma-separated numbers, or None."""
    if not text:
        return None
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise InputError(
            "(command line)",
            "--shape",
            "six comma-separated values in 0..1 (gender, age, muscle, weight, height, proportions)",
        ) from None


def options_from_args(args) -> Options:
    """The settings a command was given (flags named as the fields of Options; the others at
    their defaults), checked."""
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(Options) if hasattr(args, f.name)}
    if "shape" in given:
        given["shape"] = parse_shape(given["shape"])
    return Options(**given).validate()

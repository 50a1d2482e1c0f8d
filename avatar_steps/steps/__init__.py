"""The workflow's commands, one module per rule group (``workflow/rules/<group>.smk``).

Each module has ``cmd_*`` functions (read the inputs, call the stage functions of
:mod:`avatar_steps.pipeline` and the stage modules, write the outputs through
:mod:`avatar_steps.runfolder`) and an ``add_parser(sub)`` that registers its subcommands.
"""

import dataclasses
import sys

from avatar_steps.errors import InputError
from avatar_steps.pipeline import Options


def info(msg: str) -> None:
    """Progress and results go to stderr (stdout stays free for check's verdict)."""
    print(msg, file=sys.stderr)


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

"""The workflow's commands, one module per rule group (``workflow/rules/<group>.smk``).

Each module has ``cmd_*`` functions (read the inputs, call the stage functions of
:mod:`avatar_steps.pipeline` and the stage modules, write the outputs through
:mod:`avatar_steps.runfolder`) and an ``add_parser(sub)`` that registers its subcommands.
"""

import sys


def info(msg: str) -> None:
    """Progress and results go to stderr (stdout stays free for check's verdict)."""
    print(msg, file=sys.stderr)

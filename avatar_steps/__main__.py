import os
import sys

from avatar_steps.cli import main

rc = main()
if rc in (130, 143):
    # Ctrl-C or SIGTERM, cleaned up (the run's finally blocks have run). Where the interrupt
    # lands in an import that SciPy runs through exec() (its copy of numpy's namespace), CPython
    # 3.11 was seen to end the process by SIGINT (status -2) after this status was returned:
    # end here, with it (tests/test_hostile.py::test_ctrl_c_during_reconstruct).
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)
raise SystemExit(rc)

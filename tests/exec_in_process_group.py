#!/usr/bin/env python3
"""Run a program in a given process group, as a shell's job control does before ``exec``.

    PPC_EXEC=/path/to/program PPC_PGID=0|PGID exec_in_process_group.py ARGS...

``PPC_PGID=0`` makes the process the leader of a new group; a PGID joins that group (of the
same session). Then the program replaces this process (same pid) with ``ARGS``, so a
Ctrl-C-like ``os.killpg(PGID, SIGINT)`` reaches every member at once, as a terminal's does.
"""

import os
import sys

os.setpgid(0, int(os.environ.get("PPC_PGID", "0")))
target = os.environ["PPC_EXEC"]
os.execv(target, [target, *sys.argv[1:]])

"""Run a node module as a child process that dies with the process that started it.

``python -m aeroelastic_control.child_process MODULE [ARGS...]`` asks the
kernel (Linux ``prctl(PR_SET_PDEATHSIG)``) to send this process SIGTERM
when its parent exits, however the parent ends (SIGKILL included), then
runs ``MODULE`` as ``python -m MODULE ARGS...`` would, in this same process.
A node takes SIGTERM like Ctrl-C: it stops spinning and cleans up (the
recorder closes its bag). ``aeroelastic run --ros`` starts every node this
way, so killing the runner never leaves nodes behind.

The parent gives its pid in the environment variable :data:`PARENT_PID_ENV`;
if the parent is already gone when the request is made (it died between
starting the child and the request), the child signals itself at once. On
systems without ``prctl`` the module is run unguarded.

With :data:`START_GATE_ENV` set to ``stdin``, the child imports ``MODULE``
(and so everything it imports: rclpy, numpy, the controllers), then waits
for one line, or the end, on its standard input before running it. The
parent thus starts the process early, with the others, and lets its node
(its DDS participant) join the ROS graph only when it says: ``aeroelastic
run --ros`` starts the simulator that way, last. A signal while it waits
(the run stopped before it began) ends it quietly with exit code 0.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import runpy
import signal
import sys
from typing import Sequence

PARENT_PID_ENV = "AEROELASTIC_PARENT_PID"
"""Environment variable holding the pid of the parent the child must not outlive."""

START_GATE_ENV = "AEROELASTIC_START_GATE"
"""Environment variable: ``stdin`` makes the child wait for a line on its stdin, its imports done, before it runs."""

_PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM, parent_pid: int | None = None) -> bool:
    """Have the kernel send ``sig`` to this process when its parent exits; True if it is in force.

    Parameters
    ----------
    sig
        Signal delivered on the parent's death.
    parent_pid
        The parent's pid, if known: when this process has already been re-parented (the
        parent died first), ``sig`` is sent at once.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if parent_pid is not None and os.getppid() != parent_pid:
        os.kill(os.getpid(), sig)
    return True


def main(argv: Sequence[str] | None = None) -> None:
    """Guard this process, then run ``argv[0]`` as ``__main__`` with the remaining arguments."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print("usage: python -m aeroelastic_control.child_process MODULE [ARGS...]", file=sys.stderr)
        sys.exit(2)
    parent = os.environ.get(PARENT_PID_ENV, "")
    die_with_parent(signal.SIGTERM, int(parent) if parent.isdigit() else None)
    module, rest = args[0], args[1:]
    if os.environ.get(START_GATE_ENV) == "stdin":
        importlib.import_module(module)
        sys.modules.pop(module)  # runpy runs it afresh as __main__ (its imports stay loaded)
        try:
            sys.stdin.readline()
        except KeyboardInterrupt:
            sys.exit(0)
    sys.argv = [module, *rest]
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()

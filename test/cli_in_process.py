"""``aeroelastic ARGV`` run in this process, reported as ``subprocess.run`` would report the command.

The entry point is the console script's own (``aeroelastic_control.cli.main.main``, whose return value the script
passes to ``sys.exit``): the same parsing, checks, run and output. A subprocess spends one to two seconds of CPU
importing the command's modules before it does anything, more than most commands of a test take, so the
command-line cases of a test module run here, and one case per kind of exit that only a process shows (a signal,
an exit code through ``sys.exit``) keeps its subprocess. An exception that escapes ``main`` is printed as a
traceback on stderr with exit code 1, as the interpreter would.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import traceback
from typing import Any


def run_cli(*argv: Any, cwd: str | os.PathLike | None = None) -> subprocess.CompletedProcess:
    """``aeroelastic ARGV`` (each argument as ``str``) in ``cwd`` (default: the current directory); its exit code,
    stdout and stderr as a :class:`subprocess.CompletedProcess`."""
    from aeroelastic_control.cli.main import main

    args = [str(a) for a in argv]
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(args)
            except SystemExit as exc:  # argparse's usage errors and --help
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            except Exception:  # noqa: BLE001 - what the interpreter would print for the process
                traceback.print_exc(file=err)
                code = 1
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(["aeroelastic", *args], code, out.getvalue(), err.getvalue())

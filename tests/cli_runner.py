"""One way for the tests to run the ``eil`` command line: in a subprocess, as a user would,
with its output captured."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

EIL = [sys.executable, "-m", "eil.cli"]


def run_eil(*args, env=None, cwd=None, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python -m eil.cli ARGS`` (arguments str()-ed); returns the finished process."""
    return subprocess.run(
        [*EIL, *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout
    )


def writing_into(pid: int, folder: Path) -> bool:
    """Whether ``pid`` holds a file in ``folder`` open (eil writes outputs into an anonymous
    file there, which no directory listing shows)."""
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except FileNotFoundError:
        return False
    for fd in fds:
        try:
            if os.readlink(f"/proc/{pid}/fd/{fd}").startswith(str(folder) + "/"):
                return True
        except OSError:
            continue
    return False

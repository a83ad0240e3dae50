"""One way for the tests to run the ``eil`` command line: in a subprocess, as a user would,
with its output captured."""

from __future__ import annotations

import subprocess
import sys

EIL = [sys.executable, "-m", "eil.cli"]


def run_eil(*args, env=None, cwd=None, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python -m eil.cli ARGS`` (arguments str()-ed); returns the finished process."""
    return subprocess.run(
        [*EIL, *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd, timeout=timeout
    )

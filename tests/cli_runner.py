"""One way for the tests to run the ``eil`` command line: in a subprocess, as a user would,
with its output captured."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

from eil.cli import main

EIL = [sys.executable, "-m", "eil.cli"]
# ``eil`` under torchrun with 2 CPU processes: a free port (--standalone), and gloo on
# loopback rather than the hostname's address (tests use 127.x only)
EIL_TORCHRUN = [sys.executable, "-m", "torch.distributed.run", "--standalone"]
EIL_TORCHRUN += ["--nproc_per_node", "2", "-m", "eil.cli"]
TORCHRUN_ENV = {"OMP_NUM_THREADS": "1", "GLOO_SOCKET_IFNAME": "lo"}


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


def children(pid: int) -> list[int]:
    """The ids of the processes whose parent is ``pid``."""
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _proc_text(pid: int, name: str) -> str:
    """/proc/PID/NAME; empty when the process has exited since it was listed."""
    try:
        return Path(f"/proc/{pid}/{name}").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return ""


def alive(pid: int) -> bool:
    """Running (a zombie waiting to be reaped is dead)."""
    stat = _proc_text(pid, "stat")
    return bool(stat) and stat.rsplit(")", 1)[1].split()[0] != "Z"


def started_workers(pid: int) -> list[int]:
    """The collection workers of ``pid`` that have run their initializer: they ignore SIGINT,
    which the initializer sets after tying the worker to its parent's life. Before that a
    signal to the group, or the parent's death, finds a worker not yet ready for it."""
    ready = []
    for child in children(pid):
        if "spawn_main" not in _proc_text(child, "cmdline"):
            continue
        status = _proc_text(child, "status")
        ignored = next(
            (ln.split()[1] for ln in status.splitlines() if ln.startswith("SigIgn:")), "0"
        )
        if int(ignored, 16) & (1 << (signal.SIGINT - 1)):
            ready.append(child)
    return ready


def run_in_process(monkeypatch, capsys, *args, cwd=None) -> SimpleNamespace:
    """``eil ARGS`` run in this process as the console script runs it (no interpreter start,
    no torch import: seconds cheaper than ``run_eil``); ``returncode``, ``stdout``,
    ``stderr``. ``cwd``: the folder to run it in."""

    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    monkeypatch.setattr(sys, "argv", ["eil", *map(str, args)])
    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)
    with monkeypatch.context() as m:
        if cwd is not None:
            m.chdir(cwd)
        try:
            main()
            code = 0
        except SystemExit as exit:
            code = exit.code
        finally:
            for s, h in handlers.items():
                signal.signal(s, h)
    out = capsys.readouterr()
    return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)

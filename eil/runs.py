"""Run folders: every artifact-producing command writes one (``--out``) holding the resolved
config (config.json), metrics (metrics.json), a log (log.txt) and its artifacts.

eil owns a folder it made, and only that: creating one writes the marker ``.eil-run``
(who made it, when, and whether the work finished). An existing run is refused unless told:
``force`` replaces it, but only a folder that carries the marker and holds none of the
command's own inputs; ``resume`` continues it. For as long as a ``RunDir`` is open, no other
eil process can write the same folder (``eil.files.output_lock``). A command marks its run
complete at the very end, so a run stopped halfway (a kill, a crash) is told apart from a
finished one by ``require_complete``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from eil import EilError
from eil.files import atomic_output, output_lock

MARKER = ".eil-run"


def _inside(path: Path, folder: Path) -> bool:
    return Path(os.path.realpath(path)).is_relative_to(os.path.realpath(folder))


def read_marker(folder: Path) -> dict | None:
    """The marker of an eil run folder, None if ``folder`` carries none (or a broken one)."""
    try:
        marker = json.loads((Path(folder) / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return marker if isinstance(marker, dict) else None


def check_replaceable(folder: Path, inputs: Iterable[Path | None] = ()) -> None:
    """Refuse to delete ``folder`` unless eil made it and it holds none of ``inputs``."""
    folder = Path(folder)
    if read_marker(folder) is None:
        raise EilError(
            f"--force: {folder} was not made by eil (it has no {MARKER} marker), so it is "
            "not deleted; choose another --out or remove it yourself"
        )
    for p in inputs:
        if p is not None and _inside(p, folder):
            raise EilError(f"--force: {folder} holds this command's input {p}; not deleting it")


class RunDir:
    """An eil run folder, locked for this process while open (``close()`` or ``with``).

    ``inputs``: the files the command reads; ``force`` never deletes a folder that holds one.
    """

    def __init__(
        self,
        path: Path,
        *,
        force: bool = False,
        resume: bool = False,
        inputs: Iterable[Path | None] = (),
    ):
        self.path = Path(path)
        if force and resume:
            raise EilError("--force and --resume exclude each other")
        if self.path.exists() and not self.path.is_dir():
            raise EilError(f"{self.path} exists and is not a run folder")
        self._lock = contextlib.ExitStack()
        self._lock.enter_context(output_lock(self.path))
        try:
            self._open(force, resume, list(inputs))
        except BaseException:
            self._lock.close()
            raise
        self.resumed = resume

    def _open(self, force: bool, resume: bool, inputs: list[Path | None]) -> None:
        exists = self.path.is_dir() and any(self.path.iterdir())
        if exists and not (force or resume):
            raise EilError(f"{self.path} already exists (use --force to replace or --resume)")
        if resume and not exists:
            raise EilError(f"--resume: {self.path} holds no run to resume")
        if force and exists:
            check_replaceable(self.path, inputs)
            shutil.rmtree(self.path)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise EilError(f"cannot create run folder {self.path}: {err.strerror}") from None
        marker = read_marker(self.path) or {
            "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "command": " ".join(sys.argv),
        }
        self.write_json(MARKER, {**marker, "complete": False, "pid": os.getpid()})

    def close(self) -> None:
        self._lock.close()

    def __enter__(self) -> RunDir:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def mark_complete(self) -> None:
        """The command's work is done and every artifact written (the last thing it does)."""
        self.write_json(MARKER, {**(read_marker(self.path) or {}), "complete": True})

    def file(self, name: str) -> Path:
        return self.path / name

    def write_json(self, name: str, data: Any) -> Path:
        """Write atomically: a crash never leaves half a JSON. Non-finite numbers (which
        JSON has not) are written as null."""
        target = self.file(name)
        text = json.dumps(_finite(data), indent=2, sort_keys=True, default=_plain, allow_nan=False)
        with atomic_output(target, replace=True) as f:
            f.write((text + "\n").encode())
        return target

    def read_json(self, name: str) -> Any:
        return read_json(self.file(name))

    def log(self, message: str) -> None:
        with open(self.file("log.txt"), "a") as f:
            f.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {message}\n")


def read_json(path: Path, kind: type = dict) -> Any:
    """A JSON file eil wrote, refused with one line when missing, corrupt or not a ``kind``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise EilError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise EilError(f"{path}: not readable JSON ({type(err).__name__})") from None
    if not isinstance(data, kind):
        raise EilError(f"{path}: expected a JSON {kind.__name__}, got {type(data).__name__}")
    return data


def require_complete(path: Path, what: str, allow: bool = False) -> None:
    """Refuse a run (``path``: its folder or a file in it) whose command did not finish,
    e.g. a policy whose training was killed at epoch 2 of 6; with ``allow``, warn instead.
    Without a marker (a checkpoint copied out of its run, a run older than the marker)
    nothing can be told: a warning says so."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    marker = read_marker(folder)
    if marker is None:
        print(
            f"warning: {path} is not in an eil run folder (no {MARKER}): cannot tell "
            f"whether this {what}'s run finished",
            file=sys.stderr,
        )
        return
    if marker.get("complete"):
        return
    message = f"{folder}: this {what} run was stopped before the end; finish it with --resume"
    if not allow:
        raise EilError(f"{message}, or pass --allow-incomplete to use it as it is")
    print(f"warning: {message}; using it as it is (--allow-incomplete)", file=sys.stderr)


def is_complete(folder: Path) -> bool:
    marker = read_marker(folder)
    return bool(marker and marker.get("complete"))


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if hasattr(value, "tolist"):
        return _finite(value.tolist())
    return value


def _plain(value):
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} as JSON")

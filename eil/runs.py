"""Run folders: every artifact-producing command writes one (``--out``) holding the resolved
config (config.json), metrics (metrics.json), a log (log.txt) and its artifacts. An existing
run is refused unless told: ``force`` replaces it, ``resume`` continues it."""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

from eil import EilError


class RunDir:
    def __init__(self, path: Path, *, force: bool = False, resume: bool = False):
        self.path = Path(path)
        if force and resume:
            raise EilError("--force and --resume exclude each other")
        if self.path.exists() and not self.path.is_dir():
            raise EilError(f"{self.path} exists and is not a run folder")
        exists = self.path.is_dir() and any(self.path.iterdir())
        if exists and not (force or resume):
            raise EilError(f"{self.path} already exists (use --force to replace or --resume)")
        if resume and not exists:
            raise EilError(f"--resume: {self.path} holds no run to resume")
        if force and exists:
            shutil.rmtree(self.path)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise EilError(f"cannot create run folder {self.path}: {err.strerror}") from None
        self.resumed = resume

    def file(self, name: str) -> Path:
        return self.path / name

    def write_json(self, name: str, data: Any) -> Path:
        """Write atomically (temporary file + rename): a crash never leaves half a JSON."""
        target = self.file(name)
        tmp = target.with_name(f".{target.name}.tmp")
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=_plain) + "\n")
        tmp.replace(target)
        return target

    def read_json(self, name: str) -> Any:
        return json.loads(self.file(name).read_text())

    def log(self, message: str) -> None:
        with open(self.file("log.txt"), "a") as f:
            f.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {message}\n")


def _plain(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} as JSON")

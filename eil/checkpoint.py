"""Self-describing checkpoints (encoders, policies): written atomically, read with
``torch.load(weights_only=True)`` (tensors and plain data only, never arbitrary code)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from eil import EilError


def write(path: Path, blob: dict) -> Path:
    """Temporary file + rename: a crash never leaves half a checkpoint."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    torch.save(blob, tmp)
    os.replace(tmp, path)
    return path


def read(path: Path, fmt: str, what: str, default_name: str) -> dict:
    """The checkpoint at ``path`` (a run folder means its ``default_name``), refused with a
    clear error when missing, truncated, corrupt or not of format ``fmt``."""
    path = Path(path)
    if path.is_dir():
        path = path / default_name
    if not path.is_file():
        raise EilError(f"{what} checkpoint not found: {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated zip, pickle garbage, wrong file type
        raise EilError(f"{path}: truncated or corrupt checkpoint ({type(err).__name__})") from None
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise EilError(f"{path}: not an eil {what} checkpoint")
    blob["path"] = str(path)
    return blob

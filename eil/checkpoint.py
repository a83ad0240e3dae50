"""Self-describing checkpoints (encoders, policies): written atomically, read with
``torch.load(weights_only=True)`` (tensors and plain data only, never arbitrary code)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import torch

from eil import EilError
from eil.files import atomic_output


def write(path: Path, blob: dict) -> Path:
    """Anonymous file + link (``eil.files.atomic_output``): a crash or a kill never leaves
    half a checkpoint, nor a temporary file."""
    path = Path(path)
    with atomic_output(path, replace=True) as f:
        torch.save(blob, f)
    return path


def read(path: Path, fmt: str, what: str, default_name: str, required: Iterable[str] = ()) -> dict:
    """The checkpoint at ``path`` (a run folder means its ``default_name``), refused with a
    clear error when missing, truncated, corrupt, not of format ``fmt`` or without any of
    the ``required`` keys (those the caller goes on to use)."""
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
    check_keys(blob, required, f"{path}: {what} checkpoint")
    blob["path"] = str(path)
    return blob


def check_keys(blob: dict, required: Iterable[str], what: str) -> None:
    """Refuse ``blob`` (``what``: how the error names it) unless it holds every key in
    ``required``; the error names the missing ones."""
    missing = [k for k in required if k not in blob]
    if missing:
        raise EilError(
            f"{what} lacks {', '.join(map(repr, missing))} "
            f"(it holds {', '.join(map(repr, sorted(map(str, blob))))})"
        )

"""``eil export``: a dataset, cleaned by a selection or not, in another library's layout."""

from __future__ import annotations

from pathlib import Path

from eil import EilError
from eil.align.files import load_selection
from eil.data.export import export_robomimic


def export(
    data: Path,
    out: Path,
    selection: Path | None = None,
    *,
    all_frames: bool = False,
    force: bool = False,
) -> dict:
    """Write ``data`` to ``out`` in robomimic's layout (``eil/data/export.py``): with
    ``selection``, its kept frames only, or (``all_frames``) every frame with the
    selection's ``extraneous_pred``."""
    if all_frames and selection is None:
        raise EilError("--all-frames marks what a --selection dropped: give --selection")
    keep = load_selection(selection, data) if selection is not None else None
    return export_robomimic(data, out, keep, kept_only=not all_frames, force=force)

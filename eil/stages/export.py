"""``eil export``: a dataset, cleaned by a selection or not, in another library's layout:
robomimic's HDF5 (``eil/data/export.py``) or a LeRobotDataset (``eil/data/lerobot_export.py``,
with the ``lerobot`` extra)."""

from __future__ import annotations

from pathlib import Path
from typing import get_args

from eil import EilError
from eil.align.files import load_selection
from eil.choices import ExportFormat
from eil.data.export import export_robomimic


def export(
    data: Path,
    out: Path,
    selection: Path | None = None,
    *,
    fmt: str = "robomimic",
    all_frames: bool = False,
    force: bool = False,
) -> dict:
    """Write ``data`` to ``out`` in the layout ``fmt``: with ``selection``, its kept frames
    only, or (``all_frames``) every frame with the selection's ``extraneous_pred``."""
    if fmt not in get_args(ExportFormat):
        raise EilError(f"--format must be one of {', '.join(get_args(ExportFormat))}, got {fmt!r}")
    if all_frames and selection is None:
        raise EilError("--all-frames marks what a --selection dropped: give --selection")
    keep = load_selection(selection, data) if selection is not None else None
    if fmt == "robomimic":
        return export_robomimic(data, out, keep, kept_only=not all_frames, force=force)
    try:  # an optional extra: loaded only for this format
        from eil.data.lerobot_export import export_lerobot
    except ImportError as err:
        raise EilError(
            f"--format lerobot needs the lerobot package ({err}): pip install -e '.[lerobot]'"
        ) from None
    return export_lerobot(data, out, keep, kept_only=not all_frames, force=force)

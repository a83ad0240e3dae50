"""Looking at a dataset: its summary, the problems that keep it from being read, how well a
selection of it removes the labelled extraneous frames, and an episode as a video."""

from __future__ import annotations

from pathlib import Path

from eil import EilError
from eil.align.files import load_selection, selection_quality_of
from eil.align.metrics import format_table, selection_metrics
from eil.align.quality import quality_line
from eil.data.dataset import Dataset, check_writable
from eil.data.schema import dataset_problems
from eil.data.video import write_episode_video

__all__ = ["check_writable", "dataset_info", "dataset_problems", "selection_table", "video"]


def dataset_info(path: Path, selection: Path | None = None) -> dict:
    """``Dataset.summary()``; with ``selection`` (a selection.npz of this dataset), also the
    label-free quality it records (key ``selection_quality``) and its metrics against the
    dataset's extraneous labels (key ``selection``), each where there is one."""
    with Dataset(path) as ds:
        s = ds.summary()
        labels = [ep.extraneous for ep in ds] if selection is not None else []
    if selection is not None:
        keep = load_selection(selection, path)
        quality = selection_quality_of(selection)
        if quality is not None:
            s["selection_quality"] = quality
        if all(lab is not None for lab in labels):
            s["selection"] = selection_metrics(keep, labels)
        elif quality is None:
            raise EilError(
                f"{path}: has no extraneous labels, and {selection} records no label-free "
                "quality (align it again with this eil): nothing to score it by"
            )
    return s


def selection_table(name: str, summary: dict) -> str:
    """A selection's label metrics as a markdown table and its label-free quality's line,
    each where ``summary`` (``dataset_info``'s) holds it."""
    parts = []
    if "selection" in summary:
        parts.append(format_table({name: summary["selection"]["overall"]}))
    if "selection_quality" in summary:
        parts.append(quality_line(summary["selection_quality"]))
    return "\n".join(parts)


def video(
    path: Path,
    episode: int,
    out: Path,
    fps: int = 10,
    force: bool = False,
    selection: Path | None = None,
) -> None:
    """Episode ``episode``'s frames as an .mp4 / .gif video or a .png contact sheet,
    extraneous ones framed in red; with ``selection`` (a selection.npz of this dataset) the
    frames it dropped washed out."""
    check_writable(out, force)
    if out.suffix.lower() not in (".mp4", ".gif", ".png"):
        raise EilError(f"{out}: output must end in .mp4, .gif or .png")
    keep = None if selection is None else load_selection(selection, path)
    with Dataset(path) as ds:
        if not 0 <= episode < len(ds):
            raise EilError(f"--episode {episode}: {path} has episodes 0..{len(ds) - 1}")
        ep = ds[episode]
        frames, labels = ep.rgb[()], ep.extraneous
    dropped = None if keep is None else ~keep[episode]
    write_episode_video(frames, labels, out, fps=fps, dropped=dropped)

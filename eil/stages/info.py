"""Looking at a dataset: its summary, the problems that keep it from being read, how well a
selection of it removes the labelled extraneous frames, and an episode as a video."""

from __future__ import annotations

from pathlib import Path

from eil import EilError
from eil.align.files import load_selection
from eil.align.metrics import format_table, selection_metrics
from eil.data.dataset import Dataset, check_writable
from eil.data.schema import dataset_problems
from eil.data.video import write_episode_video

__all__ = ["check_writable", "dataset_info", "dataset_problems", "selection_table", "video"]


def dataset_info(path: Path, selection: Path | None = None) -> dict:
    """``Dataset.summary()``; with ``selection`` (a selection.npz of this dataset), also its
    metrics against the dataset's extraneous labels (key ``selection``)."""
    with Dataset(path) as ds:
        s = ds.summary()
        labels = [ep.extraneous for ep in ds] if selection is not None else []
    if selection is not None:
        if any(lab is None for lab in labels):
            raise EilError(f"{path}: has no extraneous labels to score --selection against")
        s["selection"] = selection_metrics(load_selection(selection, path), labels)
    return s


def selection_table(name: str, metrics: dict) -> str:
    """The markdown table of a selection's overall metrics (``dataset_info``'s)."""
    return format_table({name: metrics["overall"]})


def video(path: Path, episode: int, out: Path, fps: int = 10, force: bool = False) -> None:
    """Episode ``episode``'s frames as an .mp4 / .gif video or a .png contact sheet,
    extraneous ones framed in red."""
    check_writable(out, force)
    if out.suffix.lower() not in (".mp4", ".gif", ".png"):
        raise EilError(f"{out}: output must end in .mp4, .gif or .png")
    with Dataset(path) as ds:
        if not 0 <= episode < len(ds):
            raise EilError(f"--episode {episode}: {path} has episodes 0..{len(ds) - 1}")
        ep = ds[episode]
        write_episode_video(ep.rgb[()], ep.extraneous, out, fps=fps)

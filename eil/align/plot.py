"""Alignment curves in the style of the paper's figure: per demo, frame index against
reference progress; extraneous frames shaded red, kept frames solid, dropped ones dashed,
and a strip at the right edge that is green where frames are kept (so the selection can be
read against the red bands without following the path), orange where a kept frame lacks
support in the other demos, or with clean demos lies beyond their threshold
(``eil/align/quality.py``: label-free, a likely extraneous frame left in)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from eil.align.quality import Quality
from eil.align.uva import Alignment


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of every run of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def plot_alignment(
    alignment: Alignment,
    out: Path,
    extraneous: list[np.ndarray | None] | None = None,
    max_demos: int = 12,
    title: str = "",
    quality: Quality | None = None,
) -> Path:
    n = min(len(alignment.keep), max_demos)
    cols = min(n, 4)
    rows = -(-n // cols)
    fig = Figure(figsize=(3.2 * cols, 2.6 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.axis("off")
            continue
        keep, steps, frames = alignment.keep[i], alignment.steps[i], alignment.frames[i]
        labels = extraneous[i] if extraneous is not None else None
        if labels is not None:
            for a, b in _runs(labels):
                ax.axhspan(a - 0.5, b - 0.5, color="tab:red", alpha=0.2, lw=0)
        # the matched path: solid where it moves to a neighbouring kept frame, dashed where
        # it jumps over frames that were dropped
        for j in range(len(frames) - 1):
            (s0, f0), (s1, f1) = (steps[j], frames[j]), (steps[j + 1], frames[j + 1])
            gap = keep[min(f0, f1) + 1 : max(f0, f1)]
            style = "--" if (~gap).any() else "-"
            ax.plot([s0, s1], [f0, f1], style, color="tab:blue", lw=1.2)
        for a, b in _runs(keep):  # the selection itself, frame by frame
            ax.axhspan(a - 0.5, b - 0.5, xmin=0.97, xmax=1.0, color="tab:green", lw=0)
        heading = f"demo {i}: kept {keep.sum()}/{len(keep)}"
        if quality is not None:
            doubtful = ~quality.supported[i] if quality.beyond is None else quality.beyond[i]
            for a, b in _runs(keep & doubtful):
                ax.axhspan(a - 0.5, b - 0.5, xmin=0.97, xmax=1.0, color="tab:orange", lw=0)
            if quality.stability is not None:
                heading += f", stability {quality.stability[i]:.2f}"
        ax.set_ylim(-0.5, len(keep) - 0.5)
        ax.set_xlim(-0.5, 1.06 * max(int(steps.max()), 1) + 0.5)  # clear of the strip
        ax.set_title(heading, fontsize=9)
        ax.set_xlabel("reference progress", fontsize=8)
        ax.set_ylabel("frame", fontsize=8)
        ax.tick_params(labelsize=7)
    handles = [Patch(color="tab:green", label="kept frames (right edge)")]
    if quality is not None:
        what = "no support in other demos" if quality.beyond is None else "far from clean demos"
        handles.append(Patch(color="tab:orange", label=f"kept, {what}"))
    if extraneous is not None:
        handles.insert(0, Patch(color="tab:red", alpha=0.2, label="extraneous (labels)"))
    handles.append(Line2D([], [], color="tab:blue", ls="--", label="path over dropped"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    fig.savefig(out, dpi=100)
    return Path(out)

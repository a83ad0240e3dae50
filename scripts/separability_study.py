"""Can a representation tell a run's extraneous frames from its task frames by recurrence
alone? Scored by the labels (which only score), for each encoder candidate's embeddings of
an ``eil run`` and, beside them, for the recorded gripper position and the raw pixels:

- recurrence AUC: the area under the ROC curve of a frame's median distance to its nearest
  frame in each other demo, extraneous frames against task frames (0.5: chance; 1: every
  extraneous frame lies farther from the other demos than every task frame). eil's
  label-free support estimate (eil/align/quality.py) and UVA's votes rest on this: an
  extraneous stretch is one demonstrator's, and recurs in few other demos.
- clean-demo AUC: the same with the distance to the run's held-out perfect demos (their
  embeddings, heldout-embeddings*.npz beside the run's own; data/heldout.h5 for the
  position and the pixels), which eil's clean-demo estimates rest on: the held-out demos
  hold no extraneous stretch of their own for an excursion to lie near.
- loop closure in the gripper position: the frames between two frames of one demo that lie
  within ``LOOP_M`` of each other, with at least ``LOOP_PATH_M`` of travel between them. The
  sim's injected segments go out and come back to the very point they left
  (eil/sim/experts.py), so this finds them: it measures how the benchmark's segments are
  made, not something eil uses (a person does not come back to the millimetre, and Stir's
  task itself goes round).

    python scripts/separability_study.py RUN [RUN ...]

Each RUN is an ``eil run`` folder with its embeddings*.npz and data/extraneous.h5.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.distance import cdist
from scipy.stats import mannwhitneyu
from study_table import print_table

from eil.align.files import load_embeddings
from eil.align.quality import clean_distance
from eil.data.dataset import Dataset

LOOP_M = 0.005  # two frames this near close a loop ...
LOOP_PATH_M = 0.05  # ... when the gripper travelled at least this far between them
PIXEL_STRIDE = 4  # raw pixels: every 4th row and column


def recurrence(demos: list[np.ndarray]) -> np.ndarray:
    """Per frame of every demo, in order: the median over the other demos of the distance to
    their nearest frame (``clean_distance`` against all the others)."""
    return np.concatenate(
        [clean_distance([x], demos[:i] + demos[i + 1 :])[0] for i, x in enumerate(demos)]
    )


def auc(extraneous: np.ndarray, score: np.ndarray) -> float:
    """The probability that an extraneous frame scores above a task frame (ties half)."""
    pos, neg = score[extraneous], score[~extraneous]
    return float(mannwhitneyu(pos, neg).statistic / (len(pos) * len(neg)))


def in_loops(position: np.ndarray) -> np.ndarray:
    """(T,) bool: the frames strictly inside a closed loop of ``position`` (module
    docstring), each loop from its first frame to the last frame that closes it."""
    travelled = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(position, axis=0), axis=1))]
    near = cdist(position, position) < LOOP_M
    out = np.zeros(len(position), bool)
    for a in range(len(position)):
        closing = np.flatnonzero(
            near[a, a + 2 :] & (travelled[a + 2 :] - travelled[a] >= LOOP_PATH_M)
        )
        if len(closing):
            out[a + 1 : a + 2 + closing[-1]] = True
    return out


def positions_and_pixels(data: Path) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per demo of ``data`` its gripper positions and its strided pixels in [0, 1]."""
    with Dataset(data) as ds:
        position = [ep.obs("ee_pos").astype(np.float64) for ep in ds]
        pixels = [
            ep.rgb[()][:, ::PIXEL_STRIDE, ::PIXEL_STRIDE].reshape(len(ep), -1) / 255.0 for ep in ds
        ]
    return position, pixels


def clean_auc(y: np.ndarray, demos: list[np.ndarray], clean: list[np.ndarray] | None) -> str:
    """The clean-demo AUC's cell ("-" without clean demos)."""
    return "-" if clean is None else f"{auc(y, np.concatenate(clean_distance(demos, clean))):.2f}"


def study(run: Path) -> list[str]:
    """Markdown rows for ``run``: one per representation, then the loop closure."""
    data = run / "data" / "extraneous.h5"
    report = json.loads((run / "align" / "report.json").read_text())
    with Dataset(data) as ds:
        task = ds.attrs["task"]
        labels = [ep.extraneous for ep in ds]
    position, pixels = positions_and_pixels(data)
    heldout = run / "data" / "heldout.h5"
    clean_raw = positions_and_pixels(heldout) if heldout.is_file() else (None, None)
    y = np.concatenate(labels)
    chosen = report.get("encoder_candidate", 0)
    files = report.get("encoder_embeddings") or [report["embeddings"]]
    rows = []
    for k, path in enumerate(files):
        mark = " (chosen)" if k == chosen else ""
        demos = load_embeddings(Path(path), data)
        beside = Path(path).with_name("heldout-" + Path(path).name)
        clean = load_embeddings(beside, heldout) if beside.is_file() else None
        cells = f"{auc(y, recurrence(demos)):.2f} | {clean_auc(y, demos, clean)}"
        rows.append(f"| `{run.name}` | {task} | encoder {k}{mark} | {cells} | |")
    for name, demos, clean in (
        ("gripper position", position, clean_raw[0]),
        ("pixels", pixels, clean_raw[1]),
    ):
        cells = f"{auc(y, recurrence(demos)):.2f} | {clean_auc(y, demos, clean)}"
        rows.append(f"| | | {name} | {cells} | |")
    keep = ~np.concatenate([in_loops(p) for p in position])
    left = y[keep].mean() if keep.any() else 0.0
    task_kept = (keep & ~y).sum() / max(int((~y).sum()), 1)
    rows.append(
        f"| | | loop closure of the gripper position | | | {100 * left:.1f} % left, "
        f"{100 * task_kept:.1f} % of the task kept |"
    )
    return rows


def main(runs: list[str]) -> None:
    columns = [
        "run",
        "task",
        "representation",
        "recurrence AUC",
        "clean-demo AUC",
        "dropping closed loops",
    ]
    print_table(columns, runs, study)


if __name__ == "__main__":
    main(sys.argv[1:])

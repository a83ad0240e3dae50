"""Two diagnostic selections from a UVA selection and its sim demos' labels, to measure which
of its two errors costs a policy trained on it: the extraneous frames it keeps, or the task
frames it drops. Labels only measure here; no eil stage reads what this writes.

- ``less-extraneous.npz``: the selection without the extraneous frames it keeps (the task
  frames it drops stay dropped);
- ``plus-task.npz``: the selection with every task frame added (the extraneous frames it
  keeps stay kept).

    python scripts/labelled_selections.py RUN/align/selection.npz RUN/data/extraneous.h5 OUT

Train on each as on the selection itself (`eil train --data ... --selection OUT/...`) and
evaluate (`eil eval`); the policies are rows of docs/results.md's Policy evaluations.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from eil.align.files import load_selection, save_selection
from eil.align.metrics import selection_metrics
from eil.data.dataset import Dataset


def shares(keep: list[np.ndarray], extraneous: list[np.ndarray]) -> str:
    """The extraneous share left and the task frames kept, as the label metrics count them."""
    m = selection_metrics(keep, extraneous)["overall"]
    return (
        f"{100 * m['extraneous_share_after']:.1f} % extraneous left, "
        f"{100 * m['task_kept']:.1f} % of the task kept"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("selection", type=Path)
    parser.add_argument("data", type=Path, help="the demos it selects from, with their labels")
    parser.add_argument("out", type=Path, help="folder for the two selections")
    args = parser.parse_args()
    keep = load_selection(args.selection, args.data)
    with Dataset(args.data) as ds:
        labels = [ds[i].extraneous for i in range(len(ds))]
    if any(e is None for e in labels):
        raise SystemExit(f"{args.data}: its demos carry no extraneous labels")
    extraneous = [e.astype(bool) for e in labels]
    made = {
        "less-extraneous": [k & ~e for k, e in zip(keep, extraneous, strict=True)],
        "plus-task": [k | ~e for k, e in zip(keep, extraneous, strict=True)],
    }
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"{args.selection}: {shares(keep, extraneous)}")
    for name, selection in made.items():
        path = save_selection(args.out / f"{name}.npz", selection, args.data, f"diagnostic {name}")
        print(f"{path}: {shares(selection, extraneous)}")


if __name__ == "__main__":
    main()

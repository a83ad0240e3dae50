"""Which held-out demos pull an encoder's held-out Kendall's tau down? The tau that
``eil embed train`` reports is a mean over every ordered pair of held-out perfect demos
(eil/embed/metrics.py). An encoder may order most demos alike and a few backwards (a
progress cue that reverses with the direction of the motion, say): the mean then drops while
each group aligns well within itself. Per run this splits the held-out demos by the sign of
the leading eigenvector of the symmetrised pair-tau matrix (the demos that agree with one
another against those that agree with one another the other way round) and prints the
mean tau within and across the two groups, and where the demos say it (Reach's goal, Push's
cube) the mean displacement from the gripper's start to it in each group. No labels: held-out
demos are perfect.

    python scripts/heldout_tau_study.py RUN [RUN ...]

Each RUN is an ``eil run`` folder with heldout-embeddings.npz and data/heldout.h5.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from study_table import print_table

from eil.align.files import load_embeddings
from eil.data.dataset import Dataset
from eil.embed.metrics import pair_metrics

COLUMNS = ["run", "held-out tau", "group", "demos", "tau within", "tau against the other group",
           "start to goal (m, mean)"]  # fmt: skip


def pair_taus(embeddings: list[np.ndarray]) -> np.ndarray:
    """(K, K) Kendall's tau of aligning demo i to demo j (nan on the diagonal)."""
    k = len(embeddings)
    t = np.full((k, k), np.nan)
    for i in range(k):
        for j in range(k):
            if i != j:
                t[i, j] = pair_metrics(embeddings[i], embeddings[j])[1]
    return t


def groups(taus: np.ndarray) -> np.ndarray:
    """(K,) bool: the larger group of demos that order alike (the sign of the leading
    eigenvector of the symmetrised tau matrix)."""
    sym = np.nan_to_num((taus + taus.T) / 2)
    vec = np.linalg.eigh(sym)[1][:, -1]
    side = vec >= 0
    return side if side.sum() >= (~side).sum() else ~side


def goal_offsets(data: Path) -> np.ndarray | None:
    """(K, 3) from each demo's first gripper position to its goal (or cube), where the demos
    record one."""
    with Dataset(data) as ds:
        out = []
        for ep in ds:
            target = ep.attrs.get("goal", ep.attrs.get("object_start"))
            if target is None:
                return None
            out.append(np.asarray(target, float)[:3] - ep.obs("ee_pos")[0])
    return np.array(out)


def rows(run: Path) -> list[str]:
    embeddings = load_embeddings(run / "heldout-embeddings.npz")
    taus = pair_taus(embeddings)
    main = groups(taus)
    offsets = goal_offsets(run / "data" / "heldout.h5")
    out = []
    for name, g in (("main", main), ("other", ~main)):
        if not g.any():
            continue
        within = np.nanmean(taus[np.ix_(g, g)]) if g.sum() > 1 else float("nan")
        across = np.nanmean(taus[np.ix_(g, ~g)]) if (~g).any() else float("nan")
        where = "-" if offsets is None else str(np.round(offsets[g].mean(0), 3).tolist())
        out.append(
            f"| {run.name} | {np.nanmean(taus):.2f} | {name} | {int(g.sum())} | {within:.2f} | "
            f"{across:.2f} | {where} |"
        )
    return out


if __name__ == "__main__":
    print_table(COLUMNS, sys.argv[1:], rows)

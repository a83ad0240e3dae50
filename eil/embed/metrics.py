"""TCC's alignment metrics between pairs of embedded sequences: cycle-consistency accuracy
and Kendall's tau of the nearest-neighbour alignment."""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist
from scipy.stats import kendalltau


def pair_metrics(u: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """(cycle-consistency accuracy, Kendall's tau) of aligning ``u`` (N, D) to ``v`` (M, D)."""
    d = cdist(u, v, "sqeuclidean")
    nn_uv = d.argmin(1)
    back = d[:, nn_uv].argmin(0)  # nearest frame of u to each matched frame of v
    cycle = float(np.mean(back == np.arange(len(u))))
    tau = kendalltau(np.arange(len(u)), nn_uv).statistic
    return cycle, float(0.0 if np.isnan(tau) else tau)


def alignment_metrics(embeddings: list[np.ndarray]) -> dict:
    """Means over all ordered pairs of sequences."""
    cycles, taus = [], []
    for i, u in enumerate(embeddings):
        for j, v in enumerate(embeddings):
            if i != j:
                c, t = pair_metrics(u, v)
                cycles.append(c)
                taus.append(t)
    if not cycles:
        return {"cycle_consistency": float("nan"), "kendall_tau": float("nan"), "pairs": 0}
    return {
        "cycle_consistency": float(np.mean(cycles)),
        "kendall_tau": float(np.mean(taus)),
        "pairs": len(cycles),
    }

"""Alignment against a perfect reference demo (the paper's ablation, Table 6).

- NN: every reference frame picks its nearest frame in each demo; picked frames are kept.
- DTW: a monotone dynamic-time-warping path between the reference and each demo; for every
  reference frame the closest demo frame on the path is kept. The DTW is our own NumPy
  implementation, vectorised along anti-diagonals (every cell of a diagonal depends only on
  the two diagonals before it), so it costs T_ref + T_i NumPy steps per demo.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from eil import EilError
from eil.align.uva import Alignment, check_embeddings


def _reference(reference: np.ndarray, width: int) -> np.ndarray:
    ref = check_embeddings([reference], "reference")[0]
    if ref.shape[1] != width:
        raise EilError(f"reference embeddings have width {ref.shape[1]}, the demos {width}")
    return ref


def _result(keep_frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]], lengths) -> Alignment:
    keep, steps, frames, dists = [], [], [], []
    for (s, f, d), n in zip(keep_frames, lengths, strict=True):
        mask = np.zeros(n, bool)
        mask[f] = True
        keep.append(mask)
        steps.append(s)
        frames.append(f)
        dists.append(d)
    return Alignment(keep, steps, frames, dists)


def nn_alignment(embeddings: list[np.ndarray], reference: np.ndarray) -> Alignment:
    embeddings = check_embeddings(embeddings)
    ref = _reference(reference, embeddings[0].shape[1])
    out = []
    for e in embeddings:
        d = cdist(ref, e)  # (R, T)
        f = d.argmin(1)
        out.append((np.arange(len(ref)), f, d[np.arange(len(ref)), f]))
    return _result(out, [len(e) for e in embeddings])


def dtw_path(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Optimal monotone path (steps (0,1), (1,0), (1,1)) through an (R, T) cost matrix, from
    (0, 0) to (R-1, T-1); returns the path's row and column indices."""
    r, t = cost.shape
    acc = np.full((r + 1, t + 1), np.inf)
    acc[0, 0] = 0.0
    for diag in range(2, r + t + 1):  # cells (i, j) of acc with i + j = diag, 1-based
        i = np.arange(max(1, diag - t), min(r, diag - 1) + 1)
        j = diag - i
        best = np.minimum(np.minimum(acc[i - 1, j - 1], acc[i - 1, j]), acc[i, j - 1])
        acc[i, j] = cost[i - 1, j - 1] + best
    i, j = r, t
    rows, cols = [i - 1], [j - 1]
    while (i, j) != (1, 1):
        moves = ((i - 1, j - 1), (i - 1, j), (i, j - 1))
        i, j = min(moves, key=lambda m: acc[m])
        rows.append(i - 1)
        cols.append(j - 1)
    return np.array(rows[::-1]), np.array(cols[::-1])


def dtw_alignment(embeddings: list[np.ndarray], reference: np.ndarray) -> Alignment:
    embeddings = check_embeddings(embeddings)
    ref = _reference(reference, embeddings[0].shape[1])
    out = []
    for e in embeddings:
        d = cdist(ref, e)
        rows, cols = dtw_path(d)
        # per reference frame, the closest of the demo frames the path matches it with
        on_path = np.full(d.shape, np.inf)
        on_path[rows, cols] = d[rows, cols]
        f = on_path.argmin(1)
        out.append((np.arange(len(ref)), f, d[np.arange(len(ref)), f]))
    return _result(out, [len(e) for e in embeddings])


def nn(embeddings: list[np.ndarray], reference: np.ndarray) -> list[np.ndarray]:
    """Per demo a (T_i,) keep mask: the nearest neighbours of the reference's frames."""
    return nn_alignment(embeddings, reference).keep


def dtw(embeddings: list[np.ndarray], reference: np.ndarray) -> list[np.ndarray]:
    """Per demo a (T_i,) keep mask: per reference frame the best match on the DTW path."""
    return dtw_alignment(embeddings, reference).keep

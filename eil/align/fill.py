"""The frames UVA's walk jumped over that it keeps all the same (eil/align/uva.py says when
and why): the gap rule's frames that lie on the way between two selections, and
keep_short_jumps' frames skipped in a jump short against the demo's own pace, with the
parameter-free split that tells short from long. Each works on one walk's selected frame
indices and marks a keep mask in place."""

from __future__ import annotations

import numpy as np


def keep_on_the_way(e: np.ndarray, selected: np.ndarray, tol: float, mask: np.ndarray) -> None:
    """Mark the frames between consecutive selections a -> b that lie within ``tol`` of the
    segment from e[a] to e[b] (in place)."""
    for a, b in zip(selected[:-1], selected[1:], strict=True):
        if b - a < 2:
            continue
        seg = e[b] - e[a]
        x = e[a + 1 : b] - e[a]
        s = np.clip(x @ seg / max(float(seg @ seg), 1e-12), 0.0, 1.0)
        off = np.linalg.norm(x - s[:, None] * seg, axis=1)
        mask[a + 1 : b] |= off <= tol


def _paced(frames: np.ndarray) -> np.ndarray:
    """Each move of one walk (frames advanced) over the walk's mean advance per move, its
    pace (empty for a walk of one frame)."""
    d = np.diff(frames)
    return d / d.mean() if len(d) else np.zeros(0)


def _jump_ratios(frames: np.ndarray) -> tuple[float, np.ndarray]:
    """One walk's plain step (one frame) and its jumps that skip a frame, paced."""
    d = np.diff(frames)
    return (1.0 / d.mean(), _paced(frames)[d > 1]) if len(d) else (np.nan, np.zeros(0))


def short_jump_split(frames: list[np.ndarray]) -> float | None:
    """The longest jump, relative to its demo's pace, that counts as short (None: no walk
    skips a task frame at its pace, or too few jumps to split). Two Otsu splits of log
    ratios: with each walk's plain step among the skips, whether any skip falls with the
    steps (without them, a walk that skips no task frame would have its excursions split in
    two); then among the skips alone, where the short ones end."""
    steps, skips = zip(*map(_jump_ratios, frames), strict=True)
    steps = np.array(steps)[np.isfinite(steps)]
    skips = np.concatenate(skips)
    if len(skips) == 0:
        return None
    with_steps = otsu_split(np.log(np.concatenate([steps, skips])))
    if with_steps is None or not (np.log(skips) <= with_steps).any():
        return None
    split = otsu_split(np.log(skips))
    return None if split is None else float(np.exp(split))


def otsu_split(x: np.ndarray) -> float | None:
    """Otsu's threshold of 1-D values, exactly (no histogram): the largest value of the lower
    group of the two-way split with the largest between-group variance (None: all equal)."""
    x = np.sort(np.asarray(x, dtype=np.float64))
    last_low = np.flatnonzero(np.diff(x) > 0)  # splits after these indices
    if len(last_low) == 0:
        return None
    n_low = last_low + 1.0
    n_high = len(x) - n_low
    total = np.cumsum(x)
    mean_low = total[last_low] / n_low
    mean_high = (total[-1] - total[last_low]) / n_high
    between = n_low * n_high * (mean_low - mean_high) ** 2
    return float(x[last_low[between.argmax()]])


def keep_short_jumps(frames: np.ndarray, split: float, mask: np.ndarray) -> None:
    """Mark the frames skipped by each of one walk's jumps no longer than ``split`` times its
    pace (in place)."""
    short = (np.diff(frames) > 1) & (_paced(frames) <= split * (1 + 1e-9))  # split: log, exp
    for a, b in zip(frames[:-1][short], frames[1:][short], strict=True):
        mask[a + 1 : b] = True

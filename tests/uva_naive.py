"""UVA written as plain loops, one demo and one voter at a time: the benchmark's baseline and
the tests' cross-check of the vectorised :func:`eil.align.uva.uva_alignment` (same options,
same choices, same result up to float32 near-ties in the distances)."""

from __future__ import annotations

import numpy as np

from eil.align.fill import keep_on_the_way
from eil.align.uva import UVAConfig, normalize_demo, step_scale


def _nearest(frames: np.ndarray, x: np.ndarray, start: int = 0, stop: int | None = None):
    """(index, squared distance) of the frame of ``frames[start:stop]`` nearest ``x``."""
    best, best_d = -1, np.inf
    for j in range(start, len(frames) if stop is None else min(stop, len(frames))):
        d = float(((frames[j] - x) ** 2).sum())
        if d < best_d:
            best, best_d = j, d
    return best, best_d


def _first_near(frames: np.ndarray, x: np.ndarray, start: int, stop: int | None, tie: float):
    """(index, squared distance) of the first frame of ``frames[start:stop]`` whose distance
    to ``x`` is within ``tie`` of the nearest one's."""
    _, best_d = _nearest(frames, x, start, stop)
    for j in range(start, len(frames) if stop is None else min(stop, len(frames))):
        d = float(((frames[j] - x) ** 2).sum())
        if np.sqrt(max(d, 0.0)) <= np.sqrt(max(best_d, 0.0)) + tie:
            return j, d
    return -1, np.inf


def uva_loop(embeddings: list[np.ndarray], **options) -> list[np.ndarray]:
    """Keep masks, as :func:`eil.align.uva.uva`; ``options``: fields of ``UVAConfig``."""
    c = UVAConfig(**options)
    reference, lookahead, gap_ratio, stop_ratio = (
        c.reference,
        c.lookahead,
        c.gap_ratio,
        c.stop_ratio,
    )
    normalize, max_voters, wait, seed = c.normalize, c.max_voters, c.wait, c.seed
    tie_ratio = c.tie_ratio
    e = [np.asarray(x, np.float32) for x in embeddings]
    if normalize == "demo":
        e = [normalize_demo(x) for x in e]
    k = len(e)
    voters = list(range(k))
    if max_voters is not None and max_voters < k:
        voters = sorted(np.random.default_rng(seed).choice(k, max_voters, replace=False))
    cur = [0] * k
    floor = step_scale(e)
    active = [len(x) > 1 for x in e]
    selected = [[0] for _ in range(k)]
    accepted: list[list[float]] = []
    while any(active):
        votes = [dict() for _ in range(k)]
        for v in voters:
            for j in range(k):
                if j != v:
                    f, _ = _nearest(e[j], e[v][cur[v]])
                    votes[j][f] = votes[j].get(f, 0) + 1
        winners = []
        for j in range(k):
            if active[j] and votes[j]:
                top = max(votes[j].values())
                winners.append(e[j][min(f for f, c in votes[j].items() if c == top)])
        if not winners:
            break
        ref = np.mean(winners, axis=0) if reference == "mean" else np.median(winners, axis=0)
        recent = [d for row in accepted[-64:] for d in row]
        scale = max(float(np.median(recent)) if recent else 0.0, floor)
        for strict in (False, True) if wait else (True,):
            picks = {}
            for j in range(k):
                if not active[j]:
                    continue
                start = cur[j] + 1 if strict else cur[j]
                stop = None if lookahead is None else cur[j] + lookahead + 1
                if tie_ratio is None:
                    f, d = _nearest(e[j], ref, start, stop)
                else:
                    f, d = _first_near(e[j], ref, start, stop, tie_ratio * scale)
                if f > cur[j]:
                    picks[j] = (f, np.sqrt(max(d, 0.0)))
            if strict and wait:
                behind = {
                    j: (f, d)
                    for j, (f, d) in picks.items()
                    if cur[j] == 0
                    or d <= np.sqrt(max(float(((e[j][cur[j] - 1] - ref) ** 2).sum()), 0.0))
                }
                picks = behind or picks
            if picks:
                break
        if stop_ratio is not None and picks:
            recent = [d for row in accepted[-64:] for d in row] + [d for _, d in picks.values()]
            limit = stop_ratio * max(float(np.median(recent)), floor)
            for j in [j for j, (_, d) in picks.items() if d > limit]:
                del picks[j]
                active[j] = False
        accepted.append([d for _, d in picks.values()])
        for j, (f, _) in picks.items():
            selected[j].append(f)
            cur[j] = f
        for j in range(k):
            active[j] = active[j] and cur[j] < len(e[j]) - 1
    flat = [d for row in accepted for d in row]
    scale = max(float(np.median(flat)) if flat else 0.0, floor)
    keep = []
    for j in range(k):
        mask = np.zeros(len(e[j]), bool)
        mask[selected[j]] = True
        if gap_ratio > 0:
            keep_on_the_way(e[j], np.array(selected[j]), gap_ratio * scale, mask)
        keep.append(mask)
    return keep

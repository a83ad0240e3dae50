"""Unsupervised Voting-based Alignment (UVA, paper 3.2.3), vectorised over demos and frames.

Every demo walks forward through its frames in lockstep with the others. Each round:

1. Proposal: every demo's current *voting frame* proposes its nearest neighbour in each other
   demo (squared Euclidean distance in embedding space).
2. Voting: in each demo the most-proposed frame wins; the mean of the winners is a *virtual
   reference* embedding for the current task progress.
3. Selection: each demo's next voting frame is its nearest neighbour to the reference among
   the frames *after* its current one (causal).

Frames that are never a voting frame are extraneous. No demo is assumed clean.

Choices the paper leaves open, as options (defaults in brackets):

- ``reference``: mean or median of the winning frames [mean, as the paper].
- ``lookahead``: how many frames ahead selection may look [None: to the end of the demo].
- ``gap_ratio``: a frame that a selection jumps over is kept when it lies on the way, within
  ``gap_ratio`` x the distance scale of the straight segment between the two
  selected frames' embeddings [0.5; 0: never]. All demos advance one round at a time, so a
  demo slower than the others skips frames each round; those are task frames and lie on the
  way, while an extraneous stretch leaves it and is dropped.
- ``stop_ratio``: a demo's walk ends (its remaining frames are dropped) when its best next
  frame is farther from the reference than ``stop_ratio`` x the distance scale [3.0; None:
  every walk runs to the demo's last frame]. This is what ends a walk at an extraneous tail
  instead of walking through it.
- ``wait``: a demo whose current frame is nearer the reference than any later one stays
  there for the round [True; False: every demo moves every round, as the paper words it].
  Without waiting, a demo with fewer frames than the others is pushed ahead of the reference
  a frame a round and loses its end; a round in which no demo would move is redone without
  waiting, so the walk always advances.
- ``normalize``: ``"demo"`` rescales each demo's embeddings, dimension by dimension, so
  that its 5th to 95th percentile span 0 to 1 (spans under 1e-3 count as 1e-3) before
  anything else ["none"]. Features that differ in scale or offset between demos (how far
  this demo's goal is, say) then compare as fractions of the demo's own range.
- ``max_voters``: at most this many demos (a fixed random subset, ``seed``) propose in each
  round [64; None: all]. Votes then cost O(max_voters x K x T) a round instead of
  O(K^2 x T): with K = 1000 demos, 64 voters still give each demo 64 votes.

The distance scale of both rules is the median distance of the selections to their reference
(the stop rule: of the last 64 rounds), but at least the median distance between consecutive
frames: with near-exact matches the selection median is ~0 and would otherwise stop every
walk at the first bump and drop every frame of a curved path that a jump skips.

Finished demos keep voting from their last frame (they stand for "task done") but no longer
move or take part in the reference. A single demo cannot vote: UVA needs at least two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from eil import EilError


@dataclass
class Alignment:
    """Result of an alignment: per demo the keep mask, and the matched path: ``steps[i]``
    (reference progress: UVA round or reference frame) against ``frames[i]`` (frame index),
    with the embedding distance of each match."""

    keep: list[np.ndarray]  # (T_i,) bool
    steps: list[np.ndarray]  # (P_i,) int
    frames: list[np.ndarray]  # (P_i,) int
    distances: list[np.ndarray]  # (P_i,) float


def check_embeddings(embeddings: list[np.ndarray], what: str = "embeddings") -> list[np.ndarray]:
    """Refuse empty, ragged-width, non-finite or constant embeddings (every frame of a demo
    the same point: nothing to align, the mark of an untrained or broken encoder); returns
    them as float32."""
    if len(embeddings) == 0:
        raise EilError(f"{what}: no demos")
    out = []
    for i, e in enumerate(embeddings):
        e = np.asarray(e, dtype=np.float32)
        if e.ndim != 2 or e.shape[0] == 0:
            raise EilError(f"{what}: demo_{i} has shape {e.shape}, expected (T>0, D)")
        if e.shape[1] != np.asarray(embeddings[0]).shape[1]:
            raise EilError(
                f"{what}: demo_{i} has width {e.shape[1]}, demo_0 has {embeddings[0].shape[1]}"
            )
        if not np.isfinite(e).all():
            raise EilError(f"{what}: demo_{i} contains NaN or inf")
        if not e.any() or (len(e) > 1 and (e == e[0]).all()):
            raise EilError(
                f"{what}: embeddings of demo_{i} are constant: an untrained or broken encoder"
            )
        out.append(e)
    return out


def _pad(embeddings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lengths = np.array([len(e) for e in embeddings])
    k, t, d = len(embeddings), lengths.max(), embeddings[0].shape[1]
    e = np.zeros((k, t, d), np.float32)
    for i, x in enumerate(embeddings):
        e[i, : len(x)] = x
    valid = np.arange(t)[None, :] < lengths[:, None]  # (K, T)
    return e, valid, lengths


def uva_alignment(
    embeddings: list[np.ndarray],
    *,
    reference: Literal["mean", "median"] = "mean",
    lookahead: int | None = None,
    gap_ratio: float = 0.5,
    stop_ratio: float | None = 3.0,
    normalize: Literal["none", "demo"] = "none",
    max_voters: int | None = 64,
    wait: bool = True,
    seed: int = 0,
) -> Alignment:
    """UVA with its matched paths; see the module docstring for the options."""
    embeddings = check_embeddings(embeddings)
    if len(embeddings) < 2:
        raise EilError(
            "UVA needs at least two demos to vote (got one); use nn or dtw with a reference"
        )
    if lookahead is not None and lookahead < 1:
        raise EilError(f"UVA lookahead must be at least 1 frame, got {lookahead}")
    if not (math.isfinite(gap_ratio) and gap_ratio >= 0):
        raise EilError(f"UVA gap_ratio must be a finite number >= 0, got {gap_ratio}")
    if stop_ratio is not None and not (math.isfinite(stop_ratio) and stop_ratio > 0):
        raise EilError(f"UVA stop_ratio must be a finite number > 0 (or none), got {stop_ratio}")
    if reference not in ("mean", "median"):
        raise EilError(f"UVA reference must be 'mean' or 'median', got {reference!r}")
    if normalize not in ("none", "demo"):
        raise EilError(f"UVA normalize must be 'none' or 'demo', got {normalize!r}")
    if normalize == "demo":
        embeddings = [normalize_demo(x) for x in embeddings]
    e, valid, lengths = _pad(embeddings)
    k, t, _ = e.shape
    sq = np.where(valid, (e**2).sum(-1), np.inf).astype(np.float32)  # (K, T); inf: padding
    e_t = np.ascontiguousarray(e.reshape(k * t, -1).T)  # (D, K*T): one matmul a round
    rows = np.arange(k)
    voters = rows
    if max_voters is not None and max_voters < k:
        voters = np.sort(np.random.default_rng(seed).choice(k, max_voters, replace=False))
    own = voters[:, None] == rows[None, :]  # (V, K): a demo does not vote for itself
    frame_ids = np.arange(t)[None, :]
    floor = step_scale(embeddings)

    cur = np.zeros(k, dtype=np.int64)
    nn = np.zeros((len(voters), k), dtype=np.int64)  # (V, K) standing proposals
    proposed_from = np.full(len(voters), -1)  # the voting frame each proposal came from
    active = lengths > 1
    path = [[(0, 0, 0.0)] for _ in range(k)]
    accepted: list[np.ndarray] = []
    step = 0
    while active.any():
        step += 1
        # 1. proposal: each voter's voting frame -> its nearest frame in every demo
        # (only voters that moved last round propose anew; the rest stand)
        redo = np.flatnonzero(cur[voters] != proposed_from)
        if len(redo):
            q = e[voters[redo], cur[voters[redo]]]  # (R, D)
            nn[redo] = (sq[None] - 2 * (q @ e_t).reshape(len(q), k, t)).argmin(-1)
            proposed_from[redo] = cur[voters[redo]]
        # 2. voting: per demo the most-proposed frame; the reference is their mean/median
        counts = np.bincount((rows[None, :] * t + nn)[~own], minlength=k * t).reshape(k, t)
        voted = active & (counts.sum(1) > 0)
        if not voted.any():
            break
        winners = e[rows[voted], counts[voted].argmax(1)]
        ref = winners.mean(0) if reference == "mean" else np.median(winners, axis=0)
        # 3. selection: nearest to the reference among the frames after the current one
        # (with ``wait``: from the current one on, and a round where nobody moves is redone
        # strictly after the current frames, so the walk always advances)
        d_ref = sq - 2 * (e @ ref) + ref @ ref  # (K, T)
        for strict in (False, True) if wait else (True,):
            allowed = frame_ids > cur[:, None] if strict else frame_ids >= cur[:, None]
            if lookahead is not None:
                allowed &= frame_ids <= cur[:, None] + lookahead
            masked = np.where(allowed, d_ref, np.inf)
            nxt = masked.argmin(1)
            moving = active & (nxt > cur)
            if moving.any():
                break
        best = np.sqrt(np.maximum(masked[rows, nxt], 0.0))
        if stop_ratio is not None and moving.any():
            seen = np.concatenate([*accepted[-64:], best[moving]])  # recent rounds suffice
            stopped = moving & (best > stop_ratio * max(float(np.median(seen)), floor))
            active &= ~stopped
            moving &= ~stopped
        accepted.append(best[moving])
        for i in np.flatnonzero(moving):
            path[i].append((step, int(nxt[i]), float(best[i])))
        cur = np.where(moving, nxt, cur)
        active &= cur < lengths - 1

    distances = np.concatenate(accepted) if accepted else np.zeros(0)
    scale = max(float(np.median(distances)) if len(distances) else 0.0, floor)
    keep, steps, frames, dists = [], [], [], []
    for i in range(k):
        p = np.array(path[i])
        f = p[:, 1].astype(np.int64)
        mask = np.zeros(lengths[i], bool)
        mask[f] = True
        if gap_ratio > 0:
            _keep_on_the_way(embeddings[i], f, gap_ratio * scale, mask)
        keep.append(mask)
        steps.append(p[:, 0].astype(np.int64))
        frames.append(f)
        dists.append(p[:, 2])
    return Alignment(keep, steps, frames, dists)


def normalize_demo(e: np.ndarray) -> np.ndarray:
    """One demo's (T, D) embeddings, each dimension mapped so that its 5th to 95th
    percentile span 0 to 1 (spans under 1e-3 count as 1e-3)."""
    lo, hi = np.percentile(e, [5, 95], axis=0)
    return ((e - lo) / np.maximum(hi - lo, 1e-3)).astype(np.float32)


def step_scale(embeddings: list[np.ndarray]) -> float:
    """Median distance between consecutive frames: the floor of the stop rule's scale."""
    steps = [np.linalg.norm(np.diff(e, axis=0), axis=1) for e in embeddings if len(e) > 1]
    return float(np.median(np.concatenate(steps))) if steps else 0.0


def _keep_on_the_way(e: np.ndarray, selected: np.ndarray, tol: float, mask: np.ndarray) -> None:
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


def uva(embeddings: list[np.ndarray], **options) -> list[np.ndarray]:
    """Per demo a (T_i,) boolean keep mask; options as for :func:`uva_alignment`."""
    return uva_alignment(embeddings, **options).keep

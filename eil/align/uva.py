"""Unsupervised Voting-based Alignment (UVA, paper 3.2.3), vectorised over demos and frames.

Every demo walks forward through its frames in lockstep with the others. Each round:

1. Proposal: every demo's current *voting frame* proposes its nearest neighbour in each other
   demo (squared Euclidean distance in embedding space).
2. Voting: in each demo the most-proposed frame wins; the mean of the winners is a *virtual
   reference* embedding for the current task progress.
3. Selection: each demo's next voting frame is its nearest neighbour to the reference among
   the frames *after* its current one (causal).

Frames that are never a voting frame are extraneous. No demo is assumed clean.

Choices the paper leaves open, as the fields of ``UVAConfig`` (defaults in brackets):

- ``reference``: mean or median of the winning frames [mean, as the paper].
- ``lookahead``: how many frames ahead selection may look [None: to the end of the demo].
- ``gap_ratio``: a frame that a selection jumps over is kept when it lies on the way, within
  ``gap_ratio`` x the distance scale of the straight segment between the two
  selected frames' embeddings [0.5; 0: never]. All demos advance one round at a time, so a
  demo slower than the others skips frames each round; those are task frames and lie on the
  way, while an extraneous stretch leaves it and is dropped.
- ``keep_short_jumps``: the frames a walk skips in a *short* jump are kept too [False].
  A demo slower than the reference skips a few task frames every round, a walk over an
  excursion skips many at once, and the two differ most against the demo's own pace (the
  frames its walk advanced per move, on average). Every jump that skips a frame, over all
  demos, is divided by its demo's pace, and Otsu's split of the log ratios (the one
  threshold that leaves the least spread within the two groups: nothing to set) parts the
  short jumps from the long ones; but only when some skip is as short as the walks' plain
  one-frame steps are (a second split, with one step per walk among the skips): where no
  walk skips a task frame, the skips are all excursions, and a split among them alone
  would keep the shorter excursions. Unlike the gap rule it does not ask the skipped
  frames to lie on the way in embedding space, where an encoder's flat, noisy stretches
  (the middle of a Push demo) scatter them; a split is taken even without excursions, and
  then only fills the shorter of the task's own jumps.
- ``stop_ratio``: a demo's walk ends (its remaining frames are dropped) when its best next
  frame is farther from the reference than ``stop_ratio`` x the distance scale [3.0; None:
  every walk runs to the demo's last frame]. This is what ends a walk at an extraneous tail
  instead of walking through it.
- ``wait``: a demo whose current frame is nearer the reference than any later one stays
  there for the round [True; False: every demo moves every round, as the paper words it].
  Without waiting, a demo with fewer frames than the others is pushed ahead of the reference
  a frame a round and loses its end. A round in which no demo would move is redone without
  waiting for the demos that are not ahead of the reference (their next frame is no farther
  from it than their previous one), so the walk always advances; those ahead keep waiting.
  Pushing every demo on would move those ahead too: demos paced unlike the others (one
  finishing the task in 20 frames, another in 60, as Push's do) then run ahead a frame each
  stall until the stop rule ends them, and lose task frames even on perfect embeddings
  (tests/test_uva.py, test_uva_keeps_the_task_of_demos_paced_unlike_the_others).
- ``tie_ratio``: selection takes the earliest allowed frame whose distance to the reference
  is within ``tie_ratio`` x the distance scale of the nearest one [None: the nearest].
  Where the embedding is flat (a stretch of the task whose frames look alike, as the
  middle of a Push demo does to the small encoders here), the nearest frame is one of many
  near-equal ones up to the look-ahead, and a walk that jumps to it drops the task frames
  in between; the earliest near-equal frame keeps them, while an excursion, far from the
  reference, is still jumped over.
- ``normalize``: ``"demo"`` rescales each demo's embeddings, dimension by dimension, so
  that its 5th to 95th percentile span 0 to 1 (spans under 1e-3 count as 1e-3) before
  anything else ["none"]. Features that differ in scale or offset between demos (how far
  this demo's goal is, say) then compare as fractions of the demo's own range.
- ``returns``: what to do with the demos' *returns*, the stretches after which the gripper
  is back where it was (eil/align/returns.py: extraneous whatever their frames look like)
  ["off": UVA sees every frame, as the paper's does; "cut": the walk runs over each demo with
  its returns cut out; "only": the returns are dropped and every other frame kept, no walk].
  Either needs each demo's returns (``uva_alignment``'s ``returns``).
- ``max_voters``: at most this many demos (a fixed random subset, ``seed``) propose in each
  round [64; None: all]. Votes then cost O(max_voters x K x T) a round instead of
  O(K^2 x T): with K = 1000 demos, 64 voters still give each demo 64 votes.

The distance scale of the gap, stop and tie rules is the median distance of the selections to
their reference (the stop and tie rules: of the last 64 rounds), but at least the median
distance between consecutive frames: with near-exact matches the selection median is ~0 and
would otherwise stop every walk at the first bump and drop every frame of a curved path that
a jump skips.

Finished demos keep voting from their last frame (they stand for "task done") but no longer
move or take part in the reference. A single demo cannot vote: UVA needs at least two, and
with fewer than ``FEW_DEMOS`` a vote is one demo's proposal (the align stage warns).

New demos join a finished alignment with ``uva_join``: the walk runs again over old and new,
the old demos replaying their recorded walks, so their selections stay as they were.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import ConfigDict, Field

from eil import EilError
from eil.align.fill import keep_on_the_way, keep_short_jumps, short_jump_split
from eil.choices import UVANormalize, UVAReference, UVAReturns
from eil.config import Strict, validate


@dataclass
class Alignment:
    """Result of an alignment: per demo the keep mask, and the matched path: ``steps[i]``
    (reference progress: UVA round or reference frame) against ``frames[i]`` (frame index),
    with the embedding distance of each match."""

    keep: list[np.ndarray]  # (T_i,) bool
    steps: list[np.ndarray]  # (P_i,) int
    frames: list[np.ndarray]  # (P_i,) int
    distances: list[np.ndarray]  # (P_i,) float
    # keep_short_jumps' split (jumps up to this many times their demo's pace are short);
    # None where the rule is off or found no split
    jump_split: float | None = None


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


class UVAConfig(Strict):
    """UVA's options (the module docstring says what each does)."""

    model_config = ConfigDict(frozen=True)

    reference: UVAReference = "mean"
    lookahead: int | None = Field(None, ge=1)  # frames; None: to the end of the demo
    gap_ratio: float = Field(0.5, ge=0)  # 0: never keep a skipped frame
    keep_short_jumps: bool = False
    stop_ratio: float | None = Field(3.0, gt=0)  # None: every walk runs to the last frame
    tie_ratio: float | None = Field(None, gt=0)  # None: the nearest frame, ties or not
    normalize: UVANormalize = "none"
    returns: UVAReturns = "off"
    max_voters: int | None = Field(64, ge=1)  # None: every demo votes
    wait: bool = True
    seed: int = 0  # which demos vote, when not all do


def made_by(options: dict) -> str:
    """What made a UVA selection, from its options as a report holds them: UVA's walk, the
    returns alone, or the walk over the demos with their returns cut out."""
    return {"only": "the returns", "cut": "the returns, then UVA"}.get(
        options.get("returns", "off"), "UVA"
    )


# UVA as the paper words it (section 3.2.3): every demo moves to a later frame every round
# ("a causal restriction to select only in frames after the current voting frame"), nothing
# is said of keeping skipped frames, ending a walk early or bounding the look-ahead, and
# each video proposes among all K - 1 others
PAPER_UVA = UVAConfig(wait=False, gap_ratio=0.0, stop_ratio=None, lookahead=None, max_voters=None)


# Fewer demos than this, and a demo's vote is the single proposal of the one other demo: an
# extraneous match is never outvoted. UVA still runs, with a warning.
FEW_DEMOS = 3


def few_demos_warning(k: int) -> str | None:
    """What to warn a user aligning ``k`` demos with UVA, or None when ``k`` is enough."""
    if k >= FEW_DEMOS:
        return None
    return (
        f"UVA on {k} demos: each demo's vote is the other demo's single proposal, so an "
        f"extraneous match is never outvoted; align {FEW_DEMOS} or more demos together"
    )


@dataclass
class _Walk:
    """The lockstep walk's state: padded embeddings, each demo's current frame, the voters'
    standing proposals, and what was accepted so far."""

    e: np.ndarray  # (K, T, D) embeddings, zero-padded
    sq: np.ndarray  # (K, T) squared norms; inf on padding
    e_t: np.ndarray  # (D, K*T): one matmul a round
    lengths: np.ndarray  # (K,)
    voters: np.ndarray  # (V,) demo indices
    own: np.ndarray  # (V, K): a demo does not vote for itself
    cur: np.ndarray  # (K,) current voting frame
    nn: np.ndarray  # (V, K) standing proposals
    proposed_from: np.ndarray  # (V,) the voting frame each proposal came from
    active: np.ndarray  # (K,) still walking
    paths: list[list[tuple[int, int, float]]]  # per demo: (round, frame, distance)
    accepted: list[np.ndarray]  # per round: distances of the accepted selections


def _start(embeddings: list[np.ndarray], config: UVAConfig) -> _Walk:
    e, valid, lengths = _pad(embeddings)
    k, t, _ = e.shape
    voters = np.arange(k)
    if config.max_voters is not None and config.max_voters < k:
        rng = np.random.default_rng(config.seed)
        voters = np.sort(rng.choice(k, config.max_voters, replace=False))
    return _Walk(
        e=e,
        sq=np.where(valid, (e**2).sum(-1), np.inf).astype(np.float32),
        e_t=np.ascontiguousarray(e.reshape(k * t, -1).T),
        lengths=lengths,
        voters=voters,
        own=voters[:, None] == np.arange(k)[None, :],
        cur=np.zeros(k, dtype=np.int64),
        nn=np.zeros((len(voters), k), dtype=np.int64),
        proposed_from=np.full(len(voters), -1),
        active=lengths > 1,
        paths=[[(0, 0, 0.0)] for _ in range(k)],
        accepted=[],
    )


def _reference(w: _Walk, how: str) -> np.ndarray | None:
    """Steps 1 and 2 of a round: proposals, votes, and the virtual reference (None: no demo
    that still walks got a vote). Only voters that moved last round propose anew."""
    k, t, _ = w.e.shape
    rows = np.arange(k)
    redo = np.flatnonzero(w.cur[w.voters] != w.proposed_from)
    if len(redo):
        q = w.e[w.voters[redo], w.cur[w.voters[redo]]]  # (R, D)
        w.nn[redo] = (w.sq[None] - 2 * (q @ w.e_t).reshape(len(q), k, t)).argmin(-1)
        w.proposed_from[redo] = w.cur[w.voters[redo]]
    counts = np.bincount((rows[None, :] * t + w.nn)[~w.own], minlength=k * t).reshape(k, t)
    voted = w.active & (counts.sum(1) > 0)
    if not voted.any():
        return None
    winners = w.e[rows[voted], counts[voted].argmax(1)]
    return winners.mean(0) if how == "mean" else np.median(winners, axis=0)


def _select(w: _Walk, ref: np.ndarray, config: UVAConfig, floor: float):
    """Step 3: each demo's nearest frame to ``ref`` after its current one (with
    ``tie_ratio``, the earliest near-nearest): (next frames, which demos move, their
    distances). With ``wait`` the current frame counts too, and a round where nobody moves
    is redone strictly after it for the demos not ahead of ``ref``, so the walk always
    advances."""
    frame_ids = np.arange(w.e.shape[1])[None, :]
    d_ref = w.sq - 2 * (w.e @ ref) + ref @ ref  # (K, T)
    tie = None if config.tie_ratio is None else config.tie_ratio * _scale(w, floor)
    for strict in (False, True) if config.wait else (True,):
        allowed = frame_ids > w.cur[:, None] if strict else frame_ids >= w.cur[:, None]
        if config.lookahead is not None:
            allowed &= frame_ids <= w.cur[:, None] + config.lookahead
        masked = np.where(allowed, d_ref, np.inf)
        if tie is None:
            nxt = masked.argmin(1)
        else:
            dist = np.sqrt(np.maximum(masked, 0.0))
            near = dist <= dist.min(1, keepdims=True) + tie
            nxt = near.argmax(1)  # the first near-nearest frame (rows of inf: frame 0)
        moving = w.active & (nxt > w.cur)
        rows = np.arange(len(nxt))
        d_next = masked[rows, nxt]
        if strict and config.wait:
            # the reference lies behind a demo whose previous frame is nearer it than its
            # next: that demo is ahead, and keeps waiting while any other is pushed on
            d_prev = np.where(w.cur > 0, d_ref[rows, np.maximum(w.cur - 1, 0)], np.inf)
            behind = moving & (d_next <= d_prev)
            moving = behind if behind.any() else moving
        if moving.any():
            break
    best = np.sqrt(np.maximum(d_next, 0.0))
    return nxt, moving, best


def _scale(w: _Walk, floor: float, also: np.ndarray | None = None) -> float:
    """The distance scale of the stop and tie rules: the median distance of the selections
    of the last 64 rounds (and ``also``) to their reference, at least ``floor``."""
    seen = np.concatenate([*w.accepted[-64:], also if also is not None else np.zeros(0)])
    return max(float(np.median(seen)) if len(seen) else 0.0, floor)


def _advance(w: _Walk, step: int, nxt, moving, best, config: UVAConfig, floor: float) -> None:
    """Apply the stop rule, then move the demos that move and record their matches."""
    if config.stop_ratio is not None and moving.any():
        stopped = moving & (best > config.stop_ratio * _scale(w, floor, best[moving]))
        w.active &= ~stopped
        moving &= ~stopped
    w.accepted.append(best[moving])
    for i in np.flatnonzero(moving):
        w.paths[i].append((step, int(nxt[i]), float(best[i])))
    w.cur = np.where(moving, nxt, w.cur)
    w.active &= w.cur < w.lengths - 1


def _result(w: _Walk, embeddings: list[np.ndarray], config: UVAConfig, floor: float):
    distances = np.concatenate(w.accepted) if w.accepted else np.zeros(0)
    scale = max(float(np.median(distances)) if len(distances) else 0.0, floor)
    keep, steps, frames, dists = [], [], [], []
    split = None
    if config.keep_short_jumps:
        split = short_jump_split([np.array([f for _, f, _ in path]) for path in w.paths])
    for i, path in enumerate(w.paths):
        p = np.array(path)
        f = p[:, 1].astype(np.int64)
        mask = np.zeros(w.lengths[i], bool)
        mask[f] = True
        if config.gap_ratio > 0:
            keep_on_the_way(embeddings[i], f, config.gap_ratio * scale, mask)
        if split is not None:
            keep_short_jumps(f, split, mask)
        keep.append(mask)
        steps.append(p[:, 0].astype(np.int64))
        frames.append(f)
        dists.append(p[:, 2])
    return Alignment(keep, steps, frames, dists, split)


def uva_alignment(
    embeddings: list[np.ndarray],
    config: UVAConfig | None = None,
    returns: list[np.ndarray] | None = None,
) -> Alignment:
    """UVA with its matched paths; see the module docstring for the options (``returns``:
    per demo its frames in returns, for the ``returns`` option)."""
    config = config or UVAConfig()
    embeddings = check_embeddings(embeddings)
    if config.returns != "off":
        return _around_returns(embeddings, config, returns)
    if len(embeddings) < 2:
        raise EilError(
            "UVA needs at least two demos to vote (got one); use nn or dtw with a reference"
        )
    if config.normalize == "demo":
        embeddings = [normalize_demo(x) for x in embeddings]
    floor = step_scale(embeddings)
    w = _start(embeddings, config)
    step = 0
    while w.active.any():
        step += 1
        ref = _reference(w, config.reference)
        if ref is None:
            break
        nxt, moving, best = _select(w, ref, config, floor)
        _advance(w, step, nxt, moving, best, config, floor)
    return _result(w, embeddings, config, floor)


def _around_returns(
    embeddings: list[np.ndarray], config: UVAConfig, returns: list[np.ndarray] | None
) -> Alignment:
    """The ``returns`` option: every frame outside the returns kept ("only"; the path of a
    demo is then its own kept frames in order), or UVA over the demos with their returns cut
    out, mapped back to their frames ("cut"). A demo that is all returns is kept ("only")
    or walked ("cut") whole."""
    if returns is None or len(returns) != len(embeddings):
        got = "none" if returns is None else len(returns)
        raise EilError(
            f"UVA option returns={config.returns!r} needs each demo's returns "
            f"(eil.align.returns.dataset_returns): got {got} for {len(embeddings)} demos"
        )
    rest = []
    for i, (e, r) in enumerate(zip(embeddings, returns, strict=True)):
        r = np.asarray(r, bool)
        if r.shape != (len(e),):
            raise EilError(f"returns of demo_{i}: shape {r.shape}, its embeddings {len(e)} frames")
        rest.append(np.flatnonzero(~r) if (~r).any() else np.arange(len(e)))
    if config.returns == "only":
        keep = [np.isin(np.arange(len(e)), i) for e, i in zip(embeddings, rest, strict=True)]
        steps = [np.arange(len(i)) for i in rest]
        return Alignment(keep, steps, rest, [np.zeros(len(i)) for i in rest])
    inner = uva_alignment(
        [e[i] for e, i in zip(embeddings, rest, strict=True)],
        config.model_copy(update={"returns": "off"}),
    )
    keep = []
    for e, i, k in zip(embeddings, rest, inner.keep, strict=True):
        full = np.zeros(len(e), bool)
        full[i[k]] = True
        keep.append(full)
    frames = [i[f] for i, f in zip(rest, inner.frames, strict=True)]
    return Alignment(keep, inner.steps, frames, inner.distances, inner.jump_split)


def uva_join(
    old: list[np.ndarray],
    paths: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    new: list[np.ndarray],
    config: UVAConfig,
    returns: list[np.ndarray] | None = None,
) -> Alignment:
    """New demos joined to a finished UVA without moving the old demos: the walk is run again
    over old and new together, every old demo's voting frame at each round taken from its
    recorded path (``paths``: per old demo its (steps, frames, distances), as
    ``Alignment`` holds them) instead of chosen anew, so the old selections stay as they
    were while the new demos propose, vote and walk as in UVA (the old demos voting for
    them as before). Returns the new demos' alignment. Costs one UVA walk over all the
    embeddings, which the old run already holds: nothing old is embedded again. With the
    ``returns`` option "only" no walk is needed (``returns``: the new demos'); with "cut"
    the old paths run over cut demos, which a join does not rebuild: refused."""
    if config.returns == "only":
        return _around_returns(check_embeddings(new), config, returns)
    if config.returns == "cut":
        raise EilError(
            "joining demos to an alignment made with returns='cut' is not supported: "
            "align the old and new demos together"
        )
    if len(paths) != len(old):
        raise EilError(f"{len(paths)} recorded paths for {len(old)} old demos")
    embeddings = check_embeddings([*old, *new])
    if config.normalize == "demo":
        embeddings = [normalize_demo(x) for x in embeddings]
    k_old = len(old)
    floor = step_scale(embeddings)
    w = _start(embeddings, config)
    position, last = _replay(paths)
    moved = [{int(r): float(d) for r, d in zip(st[1:], di[1:], strict=True)} for st, _, di in paths]
    step = 0
    fresh = np.arange(len(embeddings)) >= k_old
    while (w.active & fresh).any():
        step += 1
        w.cur[:k_old] = [p[min(step - 1, len(p) - 1)] for p in position]
        w.active[:k_old] = last >= step
        ref = _reference(w, config.reference)
        if ref is None:
            break
        nxt, moving, best = _select(w, ref, config, floor)
        w.accepted.append(np.array([m[step] for m in moved if step in m]))
        _advance(w, step, nxt, moving & fresh, best, config, floor)
    for i, (st, fr, di) in enumerate(paths):  # the old demos' result is their recorded one
        w.paths[i] = list(zip(st.tolist(), fr.tolist(), di.tolist(), strict=True))
    both = _result(w, embeddings, config, floor)
    return Alignment(
        both.keep[k_old:], both.steps[k_old:], both.frames[k_old:], both.distances[k_old:]
    )


def _replay(paths) -> tuple[list[np.ndarray], np.ndarray]:
    """Per old demo its voting frame before each round (from round 1 on), and the last round
    it moved in: from then on it stands finished."""
    position, last = [], []
    for steps, frames, _ in paths:
        rounds = int(steps[-1]) if len(steps) else 0
        at = np.zeros(rounds + 1, np.int64)
        for r, f in zip(steps, frames, strict=True):
            at[int(r) :] = f
        position.append(at)
        last.append(rounds)
    return position, np.array(last)


def normalize_demo(e: np.ndarray) -> np.ndarray:
    """One demo's (T, D) embeddings, each dimension mapped so that its 5th to 95th
    percentile span 0 to 1 (spans under 1e-3 count as 1e-3)."""
    lo, hi = np.percentile(e, [5, 95], axis=0)
    return ((e - lo) / np.maximum(hi - lo, 1e-3)).astype(np.float32)


def step_scale(embeddings: list[np.ndarray]) -> float:
    """Median distance between consecutive frames: the floor of the stop rule's scale."""
    steps = [np.linalg.norm(np.diff(e, axis=0), axis=1) for e in embeddings if len(e) > 1]
    return float(np.median(np.concatenate(steps))) if steps else 0.0


def uva(embeddings: list[np.ndarray], **options) -> list[np.ndarray]:
    """Per demo a (T_i,) boolean keep mask; ``options``: fields of :class:`UVAConfig`."""
    return uva_alignment(embeddings, validate(UVAConfig, options, "UVA options")).keep

"""Returns (eil/align/returns.py) on synthetic gripper paths: what the rule finds, how the
clean demos set its closure, and UVA's ``returns`` options that use it."""

import numpy as np
import pytest
from synthetic_demos import synthetic_demos

from eil import EilError
from eil.align.choose import choose
from eil.align.returns import (
    ReturnsConfig,
    calibrated_closure,
    end_point,
    find_returns,
)
from eil.align.uva import UVAConfig, uva_alignment, uva_join

STEP = 0.02


def _moves(path: np.ndarray, lag: float) -> np.ndarray:
    """The moves that would have realised ``path`` with an arm that covers ``lag`` of each
    commanded move (the last frame's move: the one before it)."""
    d = np.diff(path, axis=0) / lag
    return np.vstack([d, d[-1:]])


def _task(rng, n: int, axis_aligned: bool) -> np.ndarray:
    """A path that heads for a goal and never comes back: straight, or one axis at a time
    (the discrete expert's)."""
    if not axis_aligned:
        direction = rng.normal(size=3)
        return np.cumsum(np.tile(direction / np.linalg.norm(direction) * STEP, (n, 1)), 0)
    axes = np.repeat(rng.permutation(3), int(np.ceil(n / 3)))[:n]
    steps = np.zeros((n, 3))
    steps[np.arange(n), axes] = STEP * rng.choice([-1, 1], 3)[axes]
    return np.cumsum(steps, 0)


def _excursion(rng, home: np.ndarray, legs: int, along: np.ndarray | None, error: float):
    """Out ``legs`` steps (in a random direction, or ``along`` the task) and straight back
    to a point ``error`` metres off where it left: (the frames of both legs, that point)."""
    direction = rng.normal(size=3) if along is None else along
    direction = direction / np.linalg.norm(direction)
    out = home + np.outer(np.arange(1, legs + 1), direction * STEP)
    miss = rng.normal(size=3)
    back_at = home + error * miss / np.linalg.norm(miss)
    back = out[-1] + np.outer(np.arange(1, legs) / legs, back_at - out[-1])
    return np.vstack([home, out, back]), back_at


def _demo(rng, where: str, *, n=30, legs=5, axis_aligned=False, along=False, error=0.002):
    """A task path with one excursion at ``where`` (start, middle, end): (path, moves,
    labels)."""
    task = _task(rng, n, axis_aligned)
    at = {"start": 0, "middle": n // 2, "end": n - 1}[where]
    heading = task[min(at + 1, n - 1)] - task[max(at - 1, 0)]
    frames, back_at = _excursion(rng, task[at], legs, heading if along else None, error)
    if where == "end":  # the demo ends on the way back: the last move closes it
        path = np.vstack([task[:at], frames])
        labels = np.r_[np.zeros(at, bool), np.ones(len(frames), bool)]
        moves = _moves(np.vstack([path, back_at]), 1.0)[:-1]
        return path, moves, labels
    path = np.vstack([task[:at], frames, back_at, task[at + 1 :]])
    labels = np.r_[np.zeros(at, bool), np.ones(len(frames), bool), np.zeros(n - at, bool)]
    return path, _moves(path, 1.0), labels


@pytest.mark.parametrize("where", ["start", "middle", "end"])
@pytest.mark.parametrize("along", [False, True])
def test_returns_are_found_whatever_the_excursion_looks_like(where, along):
    """An excursion found from the path alone, at the start, middle or end of a demo, also
    when it overshoots along the task's own way and backs up (frames that look like the
    task's), and no task frame with it. An overshoot is the same detour one frame later
    (from the first frame past where it left to the task's frame there), so a stretch one
    frame off either end counts as found."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        path, moves, labels = _demo(rng, where, along=along)
        (found,) = np.nonzero(find_returns(path, moves))
        (truth,) = np.nonzero(labels)
        assert len(found) and np.ptp(found) == len(found) - 1, found  # one stretch
        assert abs(found[0] - truth[0]) <= 1 and abs(found[-1] - truth[-1]) <= 1, (found, truth)


def test_a_leg_that_retraces_the_task_cells_is_found_whole():
    """The discrete demonstrator: one axis at a time, out and back through the same cells,
    with an arm that lags every command (it realises 60 % of each move). Where the leg
    starts by backing up the task's own last move, the stretch one frame earlier closes as
    exactly, and either is the same detour: its eight frames, contiguous."""
    rng = np.random.default_rng(1)
    for _ in range(10):
        task = _task(rng, 24, axis_aligned=True)
        home = task[12]
        out = home + np.cumsum(np.array([[0, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 0]]) * STEP, 0)
        path = np.vstack([task[:12], home, out, out[::-1][1:], task[12:]])
        labels = np.r_[np.zeros(12, bool), np.ones(8, bool), np.zeros(12, bool)]
        r = find_returns(path, _moves(path, 0.6))
        (found,) = np.nonzero(r)
        assert len(found) == 8 and np.ptp(found) == 7 and (r & labels).sum() >= 7, found


def test_paths_that_never_come_back_have_no_returns():
    rng = np.random.default_rng(2)
    for axis_aligned in (False, True):
        path = _task(rng, 40, axis_aligned)
        assert not find_returns(path, _moves(path, 1.0)).any()
    assert not find_returns(np.zeros((2, 3)), np.zeros((2, 3))).any()  # too short to return


def test_the_end_point_follows_the_last_move_at_the_arms_pace():
    path = np.cumsum(np.full((5, 3), 0.006), 0)
    moves = np.full((5, 3), 0.01)  # the arm covers 60 % of each commanded move
    assert np.allclose(end_point(path, moves), path[-1] + 0.006)


def test_the_clean_demos_set_the_closure():
    """A demonstrator who comes back only within 35 % of how far it went is found at the
    loosest closure that demos without excursions allow; demos whose own path comes round
    (a circle) keep it tight, with a warning."""
    rng = np.random.default_rng(3)
    demos = [_demo(rng, "middle", legs=3, error=0.021) for _ in range(10)]
    clean = []
    for _ in range(6):
        path = _task(rng, 30, axis_aligned=False)
        clean.append((path, _moves(path, 1.0)))
    config = ReturnsConfig()
    closure, share, warning = calibrated_closure(clean, config)
    assert closure == max(config.closures) and share == 0.0 and warning is None
    loose = [find_returns(p, m, config, closure) for p, m, _ in demos]
    tight = [find_returns(p, m, config, min(config.closures)) for p, m, _ in demos]
    labels = np.concatenate([lab for _, _, lab in demos])
    assert (np.concatenate(loose) & labels).sum() >= 0.9 * labels.sum()
    assert (np.concatenate(tight) & labels).sum() < 0.5 * labels.sum()

    angle = np.linspace(0, 4 * np.pi, 60)  # twice round a 5 cm circle
    circle = np.stack([0.05 * np.cos(angle), 0.05 * np.sin(angle), np.zeros(60)], 1)
    closure, share, warning = calibrated_closure([(circle, _moves(circle, 1.0))] * 3, config)
    assert closure == min(config.closures) and share > 0.3
    assert "comes back to where it was" in warning


def test_returns_config_is_checked():
    with pytest.raises(ValueError, match="closures"):
        ReturnsConfig(closures=())
    with pytest.raises(ValueError, match="closures"):
        ReturnsConfig(closures=(0.2, 1.5))
    with pytest.raises(EilError, match="must both be"):
        find_returns(np.zeros((5, 3)), np.zeros((4, 3)))


def _with_returns(seed=0):
    embs, labels = synthetic_demos(12, where="random", seed=seed)
    return embs, labels, [lab.copy() for lab in labels]  # returns found exactly


def test_uva_options_that_use_the_returns():
    embs, labels, returns = _with_returns()
    only = uva_alignment(embs, UVAConfig(returns="only"), returns)
    assert all((k == ~r).all() for k, r in zip(only.keep, returns, strict=True))
    cut = uva_alignment(embs, UVAConfig(returns="cut"), returns)
    for k, r, f, e in zip(cut.keep, returns, cut.frames, embs, strict=True):
        assert not (k & r).any() and k.sum() >= 0.9 * (~r).sum()
        assert not r[f].any() and f.max() < len(e)  # the walk's frames are the demo's own
    with pytest.raises(EilError, match="needs each demo's returns"):
        uva_alignment(embs, UVAConfig(returns="only"))
    with pytest.raises(EilError, match="shape"):
        uva_alignment(embs, UVAConfig(returns="cut"), [r[:-1] for r in returns])


def test_choose_scores_returns_candidates_beside_the_walks():
    embs, labels, returns = _with_returns(1)
    options = [UVAConfig(), UVAConfig(returns="only"), UVAConfig(returns="cut")]
    best, tried = choose([embs], options, returns=returns)
    assert len(tried) == 3 and all(c.quality.stability is not None for c in tried)
    assert tried[1].quality.stability.min() == 1.0  # dropping returns is the same on any subset


def test_joining_demos_with_returns():
    embs, labels, returns = _with_returns(2)
    joined = uva_join([], [], embs[:3], UVAConfig(returns="only"), returns[:3])
    assert all((k == ~r).all() for k, r in zip(joined.keep, returns[:3], strict=True))
    with pytest.raises(EilError, match="not supported"):
        uva_join([], [], embs[:3], UVAConfig(returns="cut"), returns[:3])

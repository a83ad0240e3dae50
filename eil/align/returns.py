"""Returns: the stretches of a demo after which the gripper is back where it was.

An extraneous segment of the kind the paper describes (section 4.1.1: the demonstrator
leaves the task's path and comes back to it) ends where it began. Nothing the task needs
happens in between, so the stretch from the frame the gripper left to the frame it is back
is extraneous whatever it looks like, even where its frames look like the task's own (an
excursion that overshoots along the way to the goal and backs up, or one that goes and
comes back along the six discrete moves the task uses, through the task's own cells). UVA
cannot tell such frames from the task: they match task frames of other demos. The gripper's
path can, and it is in every demo (``obs/ee_pos``, the commanded moves), so the rule needs no
labels and serves a real robot's demos as it serves the sim's.

A *return* is a stretch ``[i, j)`` whose end ``j`` is back within a closure ratio x the farthest
the gripper went from frame ``i`` in between, after going at least ``away_steps`` x the demo's
median step away, within ``longest`` x the demo's frames. Of overlapping returns the one that
closes nearest (relative to how far it went) is taken first, and then widened a frame either
side while the wider pair still closes within ``slack_steps`` median steps of it, and by one
more frame on one side where that holds (the arm lags a leg's first or last move): a leg
that goes and comes back along the same cells closes at every pair of frames inside it, the
outermost pair is where it left. The path includes the position after a demo's last move
(the commanded move, scaled by the demo's median ratio of realised to commanded step), so a
segment that ends a demo closes too.

How loosely a return may close is set by demos known to hold no extraneous stretch (in
``eil run`` the held-out perfect demos; on the arm, a few recorded with care): the loosest
of ``closures`` at which at most ``clean_share`` of their frames lie in returns, since every
return found there is a false one. A demonstrator who comes back only roughly (the sim's
discrete one stops within half a move) needs a loose closure, a task whose path nearly comes
back on itself a tight one, and the clean demos tell which without labels. With no clean
demos the tightest is used. A task whose expert itself comes back to where it was (a push
that goes back over the cube to reach its other side) shows returns in its clean demos even
at the tightest: the rule then takes task frames, and the align stage warns, saying how many
of the clean frames it would drop. Where the rule is one of the align candidates, eil
chooses it by the label-free score only (eil/align/choose.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ConfigDict, Field, field_validator

from eil import EilError
from eil.config import Strict
from eil.data.dataset import Dataset
from eil.robots.actions import DEFAULT_STEP_M, ActionSpace


class ReturnsConfig(Strict):
    """What counts as a return (the module docstring says what each does)."""

    model_config = ConfigDict(frozen=True)

    # back within this share of how far it went: the loosest the clean demos allow
    closures: tuple[float, ...] = (0.2, 0.3, 0.4, 0.5)
    clean_share: float = Field(0.01, ge=0, lt=1)  # of the clean frames allowed in returns
    away_steps: float = Field(2.0, gt=0)  # went at least this many median steps away
    longest: float = Field(0.5, gt=0, le=1)  # share of the demo's frames a return may span
    slack_steps: float = Field(0.5, ge=0)  # how much widening may loosen a closure

    @field_validator("closures")
    @classmethod
    def _ratios(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if not v or any(not 0 < c < 1 for c in v):
            raise ValueError(f"closures must be ratios in (0, 1), at least one; got {list(v)}")
        return tuple(sorted(v))


def end_point(path: np.ndarray, moves: np.ndarray) -> np.ndarray:
    """Where the last move took the gripper (3,): the commanded move scaled by the demo's
    median ratio of realised to commanded step (the arm lags a discrete move's command)."""
    real = np.linalg.norm(np.diff(path, axis=0), axis=1)
    wanted = np.linalg.norm(moves[:-1], axis=1)
    ok = wanted > 1e-9
    gain = float(np.median(real[ok] / wanted[ok])) if ok.any() else 1.0
    return path[-1] + gain * moves[-1]


def _closing(p: np.ndarray, i: int, span: int, away: float, closure: float):
    """The best return from frame ``i`` of path ``p``: (its closure relative to how far it
    went, its end j), or None."""
    dist = np.linalg.norm(p[i + 1 : min(len(p), i + span + 1)] - p[i], axis=1)
    if len(dist) < 2:
        return None
    far = np.maximum.accumulate(dist)[:-1]  # farthest before each candidate end
    back = dist[1:]
    ok = (far >= away) & (back <= closure * far)
    if not ok.any():
        return None
    rel = np.where(ok, back / np.maximum(far, 1e-12), np.inf)
    k = int(rel.argmin())
    return float(rel[k]), i + 2 + k


def _widen(p: np.ndarray, mask: np.ndarray, i: int, j: int, slack: float) -> tuple[int, int]:
    """A return ``[i, j)`` widened a frame either side while the wider pair closes within
    ``slack`` of it, then by one frame on one side or the other where that holds too (the arm
    lags a leg's first or last move); never over a return already taken."""

    def closes(a: int, b: int, gap: float) -> bool:
        ok = a >= 0 and b < len(p) and not mask[a:b].any()
        return ok and np.linalg.norm(p[b] - p[a]) <= gap + slack

    gap = np.linalg.norm(p[j] - p[i])
    while closes(i - 1, j + 1, gap):
        i, j = i - 1, j + 1
        gap = np.linalg.norm(p[j] - p[i])
    if closes(i - 1, j, gap):
        i -= 1
        gap = np.linalg.norm(p[j] - p[i])
    if closes(i, j + 1, gap):
        j += 1
    return i, j


def find_returns(
    path: np.ndarray,
    moves: np.ndarray,
    config: ReturnsConfig | None = None,
    closure: float | None = None,
) -> np.ndarray:
    """The frames of one demo in returns, (T,) bool; ``path`` (T, 3) the gripper's positions,
    ``moves`` (T, 3) the displacement each frame's action commanded; ``closure``: how loosely
    a return may close (None: the tightest of the config's)."""
    config = config or ReturnsConfig()
    closure = config.closures[0] if closure is None else closure
    path, moves = np.asarray(path, np.float64), np.asarray(moves, np.float64)
    if path.ndim != 2 or path.shape[1] != 3 or moves.shape != path.shape:
        raise EilError(f"returns: path {path.shape} and moves {moves.shape} must both be (T, 3)")
    t = len(path)
    if t < 3:
        return np.zeros(t, bool)
    p = np.vstack([path, end_point(path, moves)])
    step = float(np.median(np.linalg.norm(np.diff(p, axis=0), axis=1)))
    away, slack = max(config.away_steps * step, 1e-9), config.slack_steps * step
    span = max(3, int(config.longest * t))
    found = [_closing(p, i, span, away, closure) for i in range(len(p) - 2)]
    mask = np.zeros(len(p), bool)
    for _, i, j in sorted((c[0], i, c[1]) for i, c in enumerate(found) if c):
        if mask[i:j].any():
            continue
        i, j = _widen(p, mask, i, j, slack)
        mask[i:j] = True
    return mask[:t]


def gripper_paths(data: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per demo of the dataset at ``data``: its gripper positions (T, 3) and the moves its
    actions commanded (T, 3), in its own action space. Only their direction and relative
    size matter (``end_point`` scales them by what the arm realised), so a dataset without
    ``step_m`` gets the default step."""
    with Dataset(data) as ds:
        step = ds.attrs.get("step_m")
        space = ActionSpace(str(ds.attrs["action_space"]), float(step or DEFAULT_STEP_M))
        return [
            (
                np.asarray(ep.obs("ee_pos"), np.float64),
                np.array([space.to_displacement(a) for a in ep.actions]).reshape(-1, 3),
            )
            for ep in ds
        ]


def returns_share(paths, config: ReturnsConfig, closure: float) -> float:
    """The share of all frames of ``paths`` (``gripper_paths``) that lie in returns."""
    found = [find_returns(p, m, config, closure) for p, m in paths]
    return float(np.concatenate(found).mean()) if found else 0.0


@dataclass
class Returns:
    """Every demo's frames in returns, the closure they were found with, and what the clean
    demos said of it (None: no clean demos)."""

    masks: list[np.ndarray]
    closure: float
    clean_share: float | None  # of the clean frames in returns at that closure
    warning: str | None

    def report(self) -> dict:
        return {
            "frames": int(sum(m.sum() for m in self.masks)),
            "closure": self.closure,
            "clean_share": self.clean_share,
        }


def calibrated_closure(clean_paths, config: ReturnsConfig) -> tuple[float, float, str | None]:
    """The loosest of ``config.closures`` at which at most ``clean_share`` of the clean
    demos' frames (``clean_paths``, as ``gripper_paths`` gives them) lie in returns: (it, that
    share, None); the tightest, its share and a warning where none qualifies."""
    shares = {c: returns_share(clean_paths, config, c) for c in config.closures}
    allowed = [c for c, v in shares.items() if v <= config.clean_share]
    if allowed:
        return max(allowed), shares[max(allowed)], None
    tightest = config.closures[0]
    return (
        tightest,
        shares[tightest],
        f"returns: {100 * shares[tightest]:.1f} % of the clean demos' frames lie in returns "
        f"even at the tightest closure {tightest} (allowed {100 * config.clean_share:.1f} %): "
        "this task's demonstrator comes back to where it was, and dropping returns drops "
        "task frames",
    )


def dataset_returns(
    data: Path, config: ReturnsConfig | None = None, clean: Path | None = None
) -> Returns:
    """The returns of every demo of the dataset at ``data``, at the closure the clean demos
    of the dataset at ``clean`` allow (``calibrated_closure``; without them the tightest)."""
    config = config or ReturnsConfig()
    closure, share, warning = config.closures[0], None, None
    if clean is not None:
        closure, share, warning = calibrated_closure(gripper_paths(clean), config)
        warning = warning and f"{warning} ({clean})"
    masks = [find_returns(p, m, config, closure) for p, m in gripper_paths(data)]
    return Returns(masks, closure, share, warning)


def returns_for(options, data: Path, clean: Path | None = None) -> Returns | None:
    """The returns of the dataset at ``data`` (``dataset_returns``) where any of ``options``
    (UVA's) uses them, else None: nothing read."""
    if all(o.returns == "off" for o in options):
        return None
    return dataset_returns(data, clean=clean)

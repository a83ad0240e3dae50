"""Label-free quality of a selection: what a user whose demos carry no labels can judge a
selection by. Computed from the embeddings alone, so it serves a real robot's demos as it
serves the sim's; where labels exist they score the same selection beside it.

- Support. A frame is *supported* when at least ``quorum`` of the other demos (a fixed
  random ``others`` of them) hold a frame within ``ratio`` x the typical distance between a
  frame and its nearest frame in another demo. Task frames recur in every demo; an
  extraneous stretch is one demonstrator's fumble and recurs in few. Two estimates follow,
  in the units of the label metrics: the share of kept frames that are unsupported (an
  estimate of the extraneous share left) and the share of supported frames that are kept
  (of the task frames kept).
- Stability (UVA only). UVA run again on ``subsets`` random subsets of the demos (each
  ``fraction`` of them); per demo, the mean intersection over union of its kept frames in
  those runs with its kept frames in the full one. A selection that changes with which
  other demos happen to be there is not one to trust. Keeping every frame is perfectly
  stable, so stability judges the embedding and the walk, and the support estimates say how
  much was dropped.

- Clean demos (where given). Demos known to hold no extraneous stretch: in ``eil run`` the
  held-out perfect demos the encoder is validated on; on the arm, a few demos a user
  recorded with care. A frame's *distance to the clean demos* is the median, over them, of
  its distance to each one's nearest frame, and the clean frames' own distances (each
  against the other clean demos) set a threshold, their ``clean_quantile`` q. Task frames
  lie beyond it about as often as clean ones do (1 - q); counting every extraneous frame
  as beyond it, a share ``a`` of a set of frames beyond it estimates the set's extraneous
  share as (a - (1 - q)) / q. Support asks the other demos, whose own extraneous stretches
  cover much of the space an excursion passes through; the clean demos hold the task alone,
  so they see more of it. An excursion frame near the task's path still counts as task: the
  estimate of the extraneous share is low where the encoder maps an excursion onto the
  task, as UVA keeps exactly those frames.

All rest on the embedding: where the encoder maps an excursion onto the task's path, they
miss it alike. They are estimates, and the results report them beside the label metrics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import ConfigDict, Field
from scipy.spatial.distance import cdist

from eil import EilError
from eil.align.uva import UVAConfig, check_embeddings, uva_alignment
from eil.config import Strict


class QualityConfig(Strict):
    """The support and stability measures' options (the module docstring says what each
    does)."""

    model_config = ConfigDict(frozen=True)

    others: int = Field(32, ge=1)  # demos a frame is compared with
    ratio: float = Field(2.0, gt=0)  # x the median nearest-frame distance
    quorum: float = Field(0.5, gt=0, le=1)  # share of those demos that must hold a match
    subsets: int = Field(8, ge=0)  # UVA reruns for stability; 0: none
    fraction: float = Field(0.75, gt=0, lt=1)  # of the demos, in each rerun
    clean_quantile: float = Field(0.9, gt=0, lt=1)  # of the clean frames' own distances
    seed: int = 0


@dataclass
class Quality:
    """Per demo the supported frames, (UVA) the stability of its selection and (with clean
    demos) the frames beyond the clean demos' threshold."""

    supported: list[np.ndarray]  # (T_i,) bool
    stability: np.ndarray | None  # (K,) in [0, 1]; None: not computed
    beyond: list[np.ndarray] | None = None  # (T_i,) bool; None: no clean demos given
    clean_quantile: float = 0.9

    def summary(self, keep: list[np.ndarray]) -> dict:
        """Overall and per-demo figures for ``keep`` (JSON-ready)."""
        per_demo = [
            _figures(k, s, None if self.stability is None else self.stability[i])
            for i, (k, s) in enumerate(zip(keep, self.supported, strict=True))
        ]
        overall = _figures(
            np.concatenate(keep),
            np.concatenate(self.supported),
            None if self.stability is None else float(np.mean(self.stability)),
        )
        if self.stability is not None:
            overall["stability_min"] = float(np.min(self.stability))
        if self.beyond is not None:
            q = self.clean_quantile
            for k, b, figures in zip(keep, self.beyond, per_demo, strict=True):
                figures["clean_extraneous_left"] = extraneous_estimate(b[k], q)
            overall |= clean_figures(np.concatenate(keep), np.concatenate(self.beyond), q)
        return {"overall": overall, "per_demo": per_demo}


def _figures(keep: np.ndarray, supported: np.ndarray, stability) -> dict:
    kept, support = int(keep.sum()), int(supported.sum())
    out = {
        "unsupported_kept_share": int((keep & ~supported).sum()) / kept if kept else 0.0,
        "supported_kept": int((keep & supported).sum()) / support if support else 1.0,
    }
    if stability is not None:
        out["stability"] = float(stability)
    return out


def extraneous_estimate(beyond: np.ndarray, quantile: float) -> float:
    """The extraneous share of a set of frames, from which of them lie beyond the clean
    demos' threshold (the module docstring's (a - (1 - q)) / q, within [0, 1]; 0 for none)."""
    if len(beyond) == 0:
        return 0.0
    return float(np.clip((beyond.mean() - (1 - quantile)) / quantile, 0.0, 1.0))


def clean_figures(keep: np.ndarray, beyond: np.ndarray, quantile: float) -> dict:
    """The clean demos' estimates for a selection (every demo's frames, concatenated): the
    extraneous share before and after it, and the share of the task frames it keeps (the
    task frames it keeps, estimated, over those of all frames)."""
    before = extraneous_estimate(beyond, quantile)
    left = extraneous_estimate(beyond[keep], quantile)
    task = (1.0 - before) * len(keep)
    kept = (1.0 - left) * int(keep.sum())
    return {
        "clean_extraneous_before": before,
        "clean_extraneous_left": left,
        "clean_task_kept": float(min(kept / task, 1.0)) if task > 0 else 1.0,
    }


def clean_distance(embeddings: list[np.ndarray], clean: list[np.ndarray]) -> list[np.ndarray]:
    """Per demo (T_i,): each frame's distance to the clean demos, the median over them of
    its distance to each one's nearest frame."""
    return [np.median(np.stack([cdist(e, c).min(1) for c in clean], 1), 1) for e in embeddings]


def beyond_clean(
    embeddings: list[np.ndarray], clean: list[np.ndarray], quantile: float
) -> list[np.ndarray]:
    """Per demo (T_i,) bool: the frames farther from the clean demos than the ``quantile``
    of the clean frames' own distances (each clean demo against the others)."""
    if len(clean) < 2:
        raise EilError(f"clean demos: {len(clean)} given; the threshold needs at least 2")
    clean = check_embeddings(clean, "clean demos")
    if clean[0].shape[1] != embeddings[0].shape[1]:
        raise EilError(
            f"clean demos have width {clean[0].shape[1]}, the demos {embeddings[0].shape[1]}: "
            "embed both with the same encoder"
        )
    own = [clean_distance([c], clean[:i] + clean[i + 1 :])[0] for i, c in enumerate(clean)]
    threshold = float(np.quantile(np.concatenate(own), quantile))
    return [d > threshold for d in clean_distance(embeddings, clean)]


def frame_support(embeddings: list[np.ndarray], config: QualityConfig) -> list[np.ndarray]:
    """Per demo (T_i,) bool: the frames that enough other demos hold a near match for
    (every frame of a lone demo: there is nothing to compare it with)."""
    rng = np.random.default_rng(config.seed)
    k = len(embeddings)
    if k < 2:
        return [np.ones(len(e), bool) for e in embeddings]
    nearest = []  # per demo (T_i, J): distance to the nearest frame of each compared demo
    for i, e in enumerate(embeddings):
        others = np.array([j for j in range(k) if j != i])
        if len(others) > config.others:
            others = np.sort(rng.choice(others, config.others, replace=False))
        nearest.append(np.stack([cdist(e, embeddings[j]).min(1) for j in others], axis=1))
    scale = float(np.median(np.concatenate([d.ravel() for d in nearest])))
    return [(d <= config.ratio * scale).mean(1) >= config.quorum for d in nearest]


def subset_stability(
    embeddings: list[np.ndarray],
    keep: list[np.ndarray],
    uva: UVAConfig,
    config: QualityConfig,
    returns: list[np.ndarray] | None = None,
) -> np.ndarray | None:
    """Per demo the mean IoU of its kept frames over UVA reruns on random subsets with
    ``keep`` (None: no reruns asked for, or too few demos for a subset to vote;
    ``returns``: per demo its frames in returns, for UVA's ``returns`` option)."""
    k = len(embeddings)
    size = int(round(config.fraction * k))
    if config.subsets == 0 or size < 2 or size >= k:
        return None
    rng = np.random.default_rng(config.seed)
    scores: list[list[float]] = [[] for _ in range(k)]
    for _ in range(config.subsets):
        subset = np.sort(rng.choice(k, size, replace=False))
        cut = None if returns is None else [returns[i] for i in subset]
        again = uva_alignment([embeddings[i] for i in subset], uva, cut).keep
        for i, a in zip(subset, again, strict=True):
            union = int((a | keep[i]).sum())
            scores[i].append(int((a & keep[i]).sum()) / union if union else 1.0)
    # a demo no subset drew (rare with 8 subsets of 3/4) counts as stable: nothing says not
    return np.array([np.mean(s) if s else 1.0 for s in scores])


@dataclass
class FrameMarks:
    """What the quality knows of each frame whatever the selection: its support and (with
    clean demos) whether it lies beyond their threshold; computed once per encoder's
    embeddings and shared by every selection judged in them."""

    supported: list[np.ndarray]
    beyond: list[np.ndarray] | None


def frame_marks(
    embeddings: list[np.ndarray],
    config: QualityConfig | None = None,
    clean: list[np.ndarray] | None = None,
) -> FrameMarks:
    """Support of every frame, and with ``clean`` (the clean demos' embeddings, by the same
    encoder) which frames lie beyond the clean demos' threshold."""
    config = config or QualityConfig()
    beyond = None if clean is None else beyond_clean(embeddings, clean, config.clean_quantile)
    return FrameMarks(frame_support(embeddings, config), beyond)


def selection_quality(
    embeddings: list[np.ndarray],
    keep: list[np.ndarray],
    uva: UVAConfig | None = None,
    config: QualityConfig | None = None,
    clean: list[np.ndarray] | None = None,
    marks: FrameMarks | None = None,
    returns: list[np.ndarray] | None = None,
) -> Quality:
    """The frames' marks (``frame_marks``, or ``marks`` already made from the same
    embeddings and ``clean``), and with ``uva`` (the options ``keep`` came from; ``returns``
    for its ``returns`` option) the stability of each demo's selection."""
    config = config or QualityConfig()
    marks = marks or frame_marks(embeddings, config, clean)
    stability = None if uva is None else subset_stability(embeddings, keep, uva, config, returns)
    return Quality(marks.supported, stability, marks.beyond, config.clean_quantile)


def quality_line(q: dict) -> str:
    """One line of a selection's label-free quality (``Quality.summary``'s overall)."""
    line = (
        f"label-free: {100 * q['unsupported_kept_share']:.1f} % of kept frames lack support "
        f"in other demos (est. extraneous left), {100 * q['supported_kept']:.1f} % of "
        "supported frames kept (est. task kept)"
    )
    if "stability" in q:
        line += f", stability {q['stability']:.2f} (worst demo {q['stability_min']:.2f})"
    if "clean_task_kept" in q:
        line += (
            f"; against the clean demos: {100 * q['clean_extraneous_left']:.1f} % extraneous "
            f"left (at least; {100 * q['clean_extraneous_before']:.1f} % before), "
            f"{100 * q['clean_task_kept']:.1f} % of the task kept"
        )
    return line

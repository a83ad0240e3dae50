"""Choosing between sets of UVA options without labels.

A profile (or a user) may offer several sets of UVA options, say with and without per-demo
normalisation, and several encoders' embeddings of the same demos (a profile's
``embed_candidates``). UVA runs with each set on each encoder's embeddings, and the pair
with the best label-free score (``eil/align/quality.py``) is kept:

    score = supported_kept - unsupported_kept_share - (1 - stability)

the estimated share of task frames kept, less the estimated share of extraneous frames
left, less the instability of the selection over subsets of the demos. Where clean demos
are given, the first two terms are their estimates instead (``clean_task_kept`` and
``clean_extraneous_left``): support asks demos that hold extraneous stretches of their own
and is blind to much of an excursion, the clean demos hold the task alone (measured in
docs/measured/clean-demo-separability.md). Each term is a share
in [0, 1] and counts alike: a set of options that drops a tenth more of the task, leaves a
tenth more unsupported frames, or keeps a tenth different frames when a quarter of the
demos is left out, loses as much. Each selection is judged in its own encoder's embedding
space, by shares of frames, so the scores of different encoders compare; but an encoder
that maps an excursion onto the task's path hides it from its own support estimate, and
its selection then scores as clean. So with several encoders a second term counts alike:

    agreement = IoU(the selection, the frames most encoders' own best selections keep)

each encoder's best selection by its score votes for its frames, and a frame most of them
keep is in the consensus; one encoder's blind spot is outvoted by the others, which see
the excursion it hides. The choice is the best ``score + agreement``. With one encoder
the consensus is its best selection, whose agreement is 1, and the choice is the best
score. Ties go to the earlier encoder, then the earlier set. The same rule serves a user's
unlabelled real-robot demos; where labels exist they score every candidate in the report,
never choose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from eil import EilError
from eil.align.quality import Quality, QualityConfig, frame_marks, selection_quality
from eil.align.uva import Alignment, UVAConfig, uva_alignment
from eil.config import validate


@dataclass
class Candidate:
    """One set of options on one encoder's embeddings, what it selected, and how that
    selection scores without labels."""

    encoder: int  # its index in ``choose``'s encodings
    options: UVAConfig
    alignment: Alignment
    quality: Quality
    summary: dict  # Quality.summary of the selection
    score: float  # the module docstring's, of this selection alone
    agreement: float = 1.0  # IoU with the encoders' consensus (module docstring)

    @property
    def choice(self) -> float:
        """What ``choose`` ranks candidates by: score + agreement."""
        return self.score + self.agreement


def label_free_score(overall: dict) -> float:
    """The module docstring's score of a selection's overall label-free figures."""
    stability = overall.get("stability", 1.0)
    if "clean_task_kept" in overall:
        return overall["clean_task_kept"] - overall["clean_extraneous_left"] - (1.0 - stability)
    return overall["supported_kept"] - overall["unsupported_kept_share"] - (1.0 - stability)


def candidate_options(base: UVAConfig, candidates: list[dict]) -> list[UVAConfig]:
    """Each candidate's options over ``base`` (the base alone when there are none)."""
    merged = [
        validate(UVAConfig, {**base.model_dump(), **c}, f"align candidate {i}")
        for i, c in enumerate(candidates)
    ]
    if len({m for m in merged}) < len(merged):
        raise EilError("align candidates: two of them are the same set of UVA options")
    return merged or [base]


def choose(
    encodings: Sequence[list[np.ndarray]],
    options: list[UVAConfig],
    quality: QualityConfig | None = None,
    clean: Sequence[list[np.ndarray]] | None = None,
    returns: list[np.ndarray] | None = None,
) -> tuple[int, list[Candidate]]:
    """UVA with each set of ``options`` on each of ``encodings`` (per encoder, the demos'
    embeddings; ``clean``: per encoder, the clean demos' embeddings; ``returns``: per demo
    its frames in returns, for options that use them): (the index of the best-scoring
    candidate, every candidate, encoder by encoder)."""
    if not options or not encodings:
        raise EilError("no UVA options or no embeddings to choose between")
    if clean is not None and len(clean) != len(encodings):
        raise EilError(f"clean demos embedded by {len(clean)} encoders, demos by {len(encodings)}")
    out = []
    for e, embeddings in enumerate(encodings):
        marks = frame_marks(embeddings, quality, None if clean is None else clean[e])
        for o in options:
            alignment = uva_alignment(embeddings, o, returns)
            q = selection_quality(
                embeddings, alignment.keep, o, quality, marks=marks, returns=returns
            )
            summary = q.summary(alignment.keep)
            score = label_free_score(summary["overall"])
            out.append(Candidate(e, o, alignment, q, summary, score))
    agreed = consensus([c.alignment.keep for c in encoder_bests(out)])
    for c in out:
        c.agreement = iou(c.alignment.keep, agreed)
    chosen = int(np.argmax([c.choice for c in out]))  # the first of equal ones
    return chosen, out


def encoder_bests(candidates: list[Candidate]) -> list[Candidate]:
    """Each encoder's best candidate by its own score (the first of equal ones)."""
    best: dict[int, Candidate] = {}
    for c in candidates:
        if c.encoder not in best or c.score > best[c.encoder].score:
            best[c.encoder] = c
    return list(best.values())


def consensus(selections: list[list[np.ndarray]]) -> list[np.ndarray]:
    """Per demo, the frames kept by more than half of ``selections`` (each per demo a keep
    mask)."""
    demos = len(selections[0])
    return [2 * np.sum([s[d] for s in selections], axis=0) > len(selections) for d in range(demos)]


def iou(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    """Intersection over union of two selections' kept frames, over all demos (1 for two
    empty ones)."""
    both = sum(int((x & y).sum()) for x, y in zip(a, b, strict=True))
    either = sum(int((x | y).sum()) for x, y in zip(a, b, strict=True))
    return both / either if either else 1.0

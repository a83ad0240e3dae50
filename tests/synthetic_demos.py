"""Synthetic embeddings for testing and benchmarking alignment: demos that follow one shared
progress curve (with noise and their own pace) and may carry an off-path excursion; and how
a selection of them scores."""

from __future__ import annotations

import numpy as np

from eil.align.metrics import selection_metrics

FLAT_CREEP = 0.05  # progress over a ``flat`` stretch


def progress_curve(dim: int, seed: int = 0):
    """A smooth curve p in [0, 1] -> R^dim (random Fourier features), ~unit speed overall."""
    rng = np.random.default_rng(seed)
    freq = rng.uniform(0.5, 2.0, dim)
    phase = rng.uniform(0, 2 * np.pi, dim)

    def curve(p: np.ndarray) -> np.ndarray:
        return np.sin(np.pi * freq * p[:, None] + phase) / np.sqrt(dim)

    return curve


def synthetic_demos(
    k: int,
    length: int = 60,
    dim: int = 32,
    *,
    excursion: int = 16,
    where: str = "middle",
    noise: float = 0.01,
    length_jitter: float = 0.15,
    flat: float = 0.0,
    seed: int = 0,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``k`` demos of about ``length`` task frames (+- ``length_jitter``) and, if
    ``excursion`` > 0, one extraneous stretch of that many frames at the start, middle, end or
    a random place (``where``): the embedding leaves the curve along a random direction and
    comes back. With ``where="goback"`` (in the middle) it instead retraces the curve to an
    earlier task state and forward again, every frame of it a repeat of some task frame's
    progress. ``flat``: the share of the task frames, in its middle, through which progress
    creeps (5 % of the curve over them), frames an encoder hardly tells apart. Returns
    (embeddings, extraneous labels)."""
    rng = np.random.default_rng(seed + 1)
    curve = progress_curve(dim, seed)
    embs, labels = [], []
    for _ in range(k):
        n = max(2, int(round(length * rng.uniform(1 - length_jitter, 1 + length_jitter))))
        progress = np.linspace(0, 1, n)
        if flat > 0:
            a, b = 0.5 - flat / 2, 0.5 + flat / 2
            p = (1 - FLAT_CREEP) / 2  # progress where the stretch begins
            progress = np.interp(progress, [0, a, b, 1], [0, p, p + FLAT_CREEP, 1])
        task = curve(progress)
        label = np.zeros(n, bool)
        if excursion > 0:
            at = {"start": 0, "end": n, "middle": n // 2, "goback": n // 2}.get(where)
            if at is None:
                at = int(rng.integers(1, n))
            if where == "goback":
                # the task frames at-u..at-1 are done, undone on the way back, and redone
                undone = excursion // 2 + 1
                at -= undone
                first = np.arange(at, at + undone)
                away = task[np.concatenate([first, first[-2::-1]])[:excursion]]
            else:
                direction = rng.normal(size=dim)
                direction /= np.linalg.norm(direction)
                bump = np.sin(np.linspace(0, np.pi, excursion + 2)[1:-1])[:, None]
                base = task[min(at, n - 1)]
                away = base + 0.8 * bump * direction  # ~0.8 off the curve at its farthest
            task = np.concatenate([task[:at], away, task[at:]])
            label = np.concatenate([label[:at], np.ones(excursion, bool), label[at:]])
        embs.append((task + noise * rng.normal(size=task.shape)).astype(np.float32))
        labels.append(label)
    return embs, labels


def recurring_excursions(k, seed, excursion=16, clean=16):
    """Demos whose excursions all leave the task the same way at mid-task (a fumble every
    demonstrator makes alike), so that each is supported by the others' excursions; and
    ``clean`` more demos of the same task without one."""
    embs, _ = synthetic_demos(k + clean, noise=0.01, excursion=0, seed=seed, length_jitter=0.3)
    embs, spare = embs[:k], embs[k:]
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=embs[0].shape[1])
    direction /= np.linalg.norm(direction)
    bump = np.sin(np.linspace(0, np.pi, excursion + 2)[1:-1])[:, None]
    out, labels = [], []
    for e in embs:
        at = len(e) // 2
        away = e[at] + 0.8 * bump * direction + 0.01 * rng.normal(size=(excursion, e.shape[1]))
        out.append(np.concatenate([e[:at], away, e[at:]]).astype(np.float32))
        labels.append(
            np.r_[np.zeros(at, bool), np.ones(excursion, bool), np.zeros(len(e) - at, bool)]
        )
    return out, labels, spare


def recall_and_task_kept(keep: list[np.ndarray], labels: list[np.ndarray]) -> tuple[float, float]:
    """A selection's recall of the extraneous frames and share of the task frames kept."""
    m = selection_metrics(keep, labels)["overall"]
    return m["recall"], m["task_kept"]

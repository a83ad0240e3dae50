"""The embed stage: train a frame encoder (TCC / TCN), fit a temporal head over one, and
encode a dataset into an embeddings file (``eil/embed``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from eil.data.dataset import Dataset, check_writable
from eil.embed.encode import encode, load_checked, save_embeddings
from eil.embed.temporal import TemporalConfig, train_temporal
from eil.embed.train import EmbedTrainConfig, train

__all__ = ["EmbedTrainConfig", "TemporalConfig", "encode_dataset", "train", "train_temporal"]


def encode_dataset(
    encoder: Path,
    data: Path,
    out: Path,
    *,
    force: bool = False,
    on_demo: Callable[[int, int], None] | None = None,
) -> list[np.ndarray]:
    """Embed every frame of ``data`` with the encoder (or temporal) run ``encoder`` into the
    .npz ``out``; ``on_demo(i, n)`` after demo ``i`` of ``n``. Every check (the output, the
    dataset, the encoder against it) comes before the first demo is encoded."""
    check_writable(out, force)
    with Dataset(data) as ds:
        n = len(ds)
    loaded = load_checked(encoder, data)
    progress = None if on_demo is None else (lambda i: on_demo(i, n))
    embs = encode(encoder, data, on_demo=progress, loaded=loaded)
    save_embeddings(out, embs, data, str(encoder))
    return embs

"""Alignment of demos by their embeddings: UVA (no reference), NN and DTW (with one)."""

from eil.align.reference import dtw, dtw_alignment, nn, nn_alignment
from eil.align.uva import Alignment, UVAConfig, uva, uva_alignment

__all__ = [
    "Alignment",
    "UVAConfig",
    "dtw",
    "dtw_alignment",
    "nn",
    "nn_alignment",
    "uva",
    "uva_alignment",
]

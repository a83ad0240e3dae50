"""Action-conditioned TCC embeddings (paper 3.2.2) and the TCN baseline."""

from eil.embed.encode import encode

__all__ = ["encode"]

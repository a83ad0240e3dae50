"""Seeding by (seed, index): an episode's randomness is a function of the run's seed and the
episode's index alone, whatever the order or the number of processes that produce it."""

from __future__ import annotations

import numpy as np


def episode_seeds(seed: int, index: int) -> tuple[int, np.random.Generator]:
    """(scene seed, injection RNG) of episode ``index``: a function of (seed, index) only."""
    scene, inject = np.random.SeedSequence([seed, index]).spawn(2)
    return int(scene.generate_state(1)[0]), np.random.default_rng(inject)

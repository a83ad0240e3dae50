"""The train stage: behaviour cloning on all frames (BC), a selection (EIL) or perfect demos
(Oracle), in a run folder (``eil/policy/train.py``)."""

from __future__ import annotations

from eil.policy.train import BCTrainConfig, train_policy

__all__ = ["BCTrainConfig", "train_policy"]

"""(image, state, action) frames for behaviour cloning, from a dataset and optionally a
selection (the frames UVA kept)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from eil import EilError
from eil.data.dataset import Dataset


@dataclass
class Frames:
    rgb: torch.Tensor  # (N, H, W, 3) uint8
    states: torch.Tensor  # (N, 6) float32 raw: ee_pos, ee_vel
    actions: torch.Tensor  # (N, 3) float32 or (N,) int64
    demo: np.ndarray  # (N,) the demo each frame comes from

    def __len__(self) -> int:
        return self.rgb.shape[0]


def load_frames(path: Path, demos: list[int], selection: list[np.ndarray] | None = None) -> Frames:
    """Frames of ``demos``; with ``selection``, only the kept ones."""
    rgb, states, actions, demo_ids = [], [], [], []
    with Dataset(path) as ds:
        for i in demos:
            ep = ds[i]
            if not ep.has("actions"):
                raise EilError(f"{path}: demo_{i} has no actions to imitate")
            keep = np.ones(len(ep), bool) if selection is None else selection[i]
            rgb.append(ep.rgb[()][keep])
            states.append(np.concatenate([ep.obs("ee_pos"), ep.obs("ee_vel")], axis=1)[keep])
            actions.append(ep.actions[keep])
            demo_ids.append(np.full(int(keep.sum()), i))
    if not rgb or sum(len(r) for r in rgb) == 0:
        raise EilError(f"{path}: no frames to train on (demos {demos[:5]}...)")
    return Frames(
        rgb=torch.from_numpy(np.concatenate(rgb)),
        states=torch.from_numpy(np.concatenate(states).astype(np.float32)),
        actions=torch.from_numpy(np.concatenate(actions)),
        demo=np.concatenate(demo_ids),
    )

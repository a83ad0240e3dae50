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


def chunk_steps(demo: np.ndarray, chunk: int) -> tuple[torch.Tensor, torch.Tensor]:
    """For frames in demo order (``demo``: each frame's demo, as ``Frames.demo``): the index
    of each frame and of its next ``chunk - 1`` frames in the same demo, (N, chunk), and which
    of them exist, (N, chunk) bool; past a demo's end the index repeats its last frame, masked out.
    In a selection the next frame is the next one kept: the demo as it is imitated."""
    n = len(demo)
    idx = np.arange(n)[:, None] + np.arange(chunk)[None, :]
    # the last frame of each frame's demo: frames are contiguous per demo
    ends = np.flatnonzero(np.r_[demo[1:] != demo[:-1], True])
    last = ends[np.searchsorted(ends, np.arange(n))]
    exists = idx <= last[:, None]
    idx = np.minimum(idx, last[:, None])
    return torch.from_numpy(idx), torch.from_numpy(exists)

"""The temporal head itself: a causal GRU over a frame encoder's embeddings, its checkpoint
(``temporal.pt``) and applying it. Training is ``eil/embed/temporal.py``; encoding a dataset
through a frame encoder and its head is ``eil/embed/encode.py``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from eil import EilError
from eil import checkpoint as files
from eil.data.dataset import Dataset
from eil.embed.data import gripper_states
from eil.embed.targets import target_width

FORMAT = "eil-temporal/1"
FILE = "temporal.pt"


class TemporalHead(torch.nn.Module):
    """(B, T, F) per-frame inputs -> (B, T, width) outputs; causal in T."""

    def __init__(self, in_dim: int, hidden: int, width: int):
        super().__init__()
        self.gru = torch.nn.GRU(in_dim, hidden, batch_first=True)
        self.out = torch.nn.Linear(hidden, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.gru(x)[0])


def is_temporal(path: Path) -> bool:
    """Whether ``path`` is a temporal run folder or its checkpoint."""
    path = Path(path)
    return (path / FILE).is_file() if path.is_dir() else path.name == FILE


def demo_states(dataset: Path) -> list[np.ndarray]:
    """Per demo (T, 6): gripper position and velocity."""
    with Dataset(dataset) as ds:
        return [gripper_states(ep) for ep in ds]


def head_inputs(kind: str, embs: list[np.ndarray], states: list[np.ndarray], mean, std) -> list:
    """Per demo the (T, F) GRU inputs of ``kind`` (TemporalConfig.inputs)."""
    if len(embs) != len(states):
        raise EilError(f"{len(embs)} embedded demos for a dataset of {len(states)}")
    out = []
    for e, s in zip(embs, states, strict=True):
        parts = [e] if kind != "state" else []
        if kind != "embedding":
            parts.append((s - mean) / std)
        out.append(torch.from_numpy(np.concatenate(parts, axis=1).astype(np.float32)))
    return out


@torch.no_grad()
def apply_head(head: TemporalHead, seqs: list[torch.Tensor]) -> list[np.ndarray]:
    head.eval()
    return [head(x[None])[0].numpy().astype(np.float32) for x in seqs]


def load_blob(path: Path) -> dict:
    keys = ("config", "encoder", "in_dim", "state_mean", "state_std", "head")
    return files.read(path, FORMAT, "temporal head", FILE, required=keys)


def encode_temporal(blob: dict, dataset: Path, frame_embeddings: list[np.ndarray]) -> list:
    """The outputs of the head in ``blob`` (``load_blob``) for every demo of ``dataset``,
    from the demos' embeddings by the frame encoder the head carries
    (``eil.embed.encode.encode`` computes them and calls this)."""
    cfg = blob["config"]
    head = TemporalHead(blob["in_dim"], cfg["hidden"], target_width(cfg["target"]))
    head.load_state_dict(blob["head"])
    mean, std = blob["state_mean"].numpy(), blob["state_std"].numpy()
    return apply_head(
        head, head_inputs(cfg["inputs"], frame_embeddings, demo_states(dataset), mean, std)
    )

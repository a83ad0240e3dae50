"""Encode every frame of a dataset with a trained encoder: one (T_i, D) array per demo.

The encoder is a frame encoder (``eil embed train``) or a temporal head over one
(``eil embed temporal``, see ``eil/embed/temporal.py``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from eil import EilError
from eil.data.dataset import save_demo_arrays
from eil.embed import checkpoint
from eil.embed.data import check_compatible, dataset_spec, load_demos
from eil.embed.head import encode_temporal, is_temporal, load_blob


def load_checked(run: Path, dataset: Path, device: str = "cpu") -> tuple:
    """The frame encoder of ``run`` (of a temporal run: the one its head reads), after
    checking it fits ``dataset`` (actions, image size)."""
    if is_temporal(run):  # the head rides along, so encode() need not load it again
        outer = load_blob(run)
        blob = {**outer["encoder"], "path": outer["path"], "temporal": outer}
    else:
        blob = checkpoint.load_blob(run)
    model, blob = checkpoint.model_from_blob(blob, device)
    where = f"encoder {blob['path']}"
    task = (blob.get("data") or {}).get("task")
    check_compatible(model.config, Path(dataset), dataset_spec(dataset), where, task)
    return model, blob


@torch.no_grad()
def encode(
    run: Path,
    dataset: Path,
    batch: int = 256,
    device: str = "cpu",
    on_demo: Callable[[int], None] | None = None,
    loaded: tuple | None = None,
) -> list[np.ndarray]:
    """Embeddings of every frame of ``dataset`` with the encoder of ``run``
    (``loaded``: the result of ``load_checked`` when the caller already has it)."""
    model, blob = loaded or load_checked(run, dataset, device)
    cfg = model.config
    mean, std = blob["state_mean"], blob["state_std"]
    out = []
    for i, demo in enumerate(load_demos(Path(dataset), cfg.uses_action)):
        parts = []
        for s in range(0, len(demo), batch):
            idx = slice(s, s + batch)
            actions = demo.actions[idx].to(device) if cfg.uses_action else None
            states = ((demo.states[idx] - mean) / std).to(device)
            parts.append(model(demo.rgb[idx].to(device), actions, states).cpu())
        out.append(torch.cat(parts).numpy().astype(np.float32))
        if on_demo is not None:
            on_demo(i)
    if "temporal" in blob:
        return encode_temporal(blob["temporal"], dataset, out)
    return out


def save_embeddings(path: Path, embeddings: list[np.ndarray], dataset: Path, encoder: str) -> Path:
    """``demo_<i>`` arrays plus the dataset's path and checksum (written atomically)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise EilError(f"{path}: embeddings are written as .npz")
    return save_demo_arrays(path, embeddings, dataset, encoder=encoder)


class FrameEncoder:
    """The frame encoder of a run (of a temporal run: the one its head reads), one frame at
    a time: what an embedding reward calls at every step of an episode."""

    def __init__(self, run: Path, dataset: Path, device: str = "cpu"):
        self.model, blob = load_checked(run, dataset, device)
        self.mean, self.std, self.device = blob["state_mean"], blob["state_std"], device

    @torch.no_grad()
    def __call__(self, rgb: np.ndarray, action, ee_pos: np.ndarray, ee_vel: np.ndarray):
        """(D,) float32 embedding of one (H, W, 3) uint8 frame and the action taken from it."""
        cfg = self.model.config
        image = torch.from_numpy(np.ascontiguousarray(rgb))[None].to(self.device)
        actions = None
        if cfg.uses_action:
            actions = torch.as_tensor(np.asarray(action)[None]).to(self.device)
        state = torch.from_numpy(np.concatenate([ee_pos, ee_vel]).astype(np.float32))[None]
        state = ((state - self.mean) / self.std).to(self.device)
        return self.model(image, actions, state)[0].cpu().numpy().astype(np.float32)

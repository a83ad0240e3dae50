"""Demonstrations as in-memory tensors for embedding training and encoding."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from eil import EilError
from eil.data.dataset import Dataset
from eil.embed.encoders import EncoderConfig


@dataclass
class Demo:
    rgb: torch.Tensor  # (T, H, W, 3) uint8
    actions: torch.Tensor | None  # (T, 3) float32 or (T,) int64
    states: torch.Tensor  # (T, 6) float32: ee_pos, ee_vel (raw)
    extraneous: np.ndarray | None  # (T,) bool, ground truth (evaluation only)

    def __len__(self) -> int:
        return self.rgb.shape[0]


def dataset_spec(path: Path) -> dict:
    with Dataset(path) as ds:
        a = ds.attrs
        return {
            "task": a.get("task"),
            "action_space": a.get("action_space"),
            "image_size": a.get("image_size"),
            "episodes": len(ds),
        }


def check_compatible(
    config: EncoderConfig, path: Path, spec: dict, what: str, task: str | None = None
) -> None:
    """Refuse a dataset whose action space or image size does not fit ``config``, or whose
    task is not ``task`` (the task the encoder learns or learned; None: not known)."""
    if task is not None and spec.get("task") is not None and spec["task"] != task:
        raise EilError(f"{path}: {spec['task']} demos, but the {what} is of {task}")
    if config.uses_action and spec["action_space"] != config.action_space:
        raise EilError(
            f"{path}: {spec['action_space']} actions, but the {what} is {config.action_space}"
        )
    if spec["image_size"] != config.image_size:
        raise EilError(
            f"{path}: images are {spec['image_size']} px, the {what} expects {config.image_size} px"
        )


def gripper_states(ep) -> np.ndarray:
    """(T, 6) float32: one episode's gripper position and velocity (raw)."""
    return np.concatenate([ep.obs("ee_pos"), ep.obs("ee_vel")], axis=1).astype(np.float32)


def load_demos(path: Path, need_actions: bool, indices: list[int] | None = None) -> list[Demo]:
    demos = []
    with Dataset(path) as ds:
        for i in indices if indices is not None else range(len(ds)):
            ep = ds[i]
            if need_actions and not ep.has("actions"):
                raise EilError(f"{path}: demo_{i} has no actions (needed by these inputs)")
            actions = torch.from_numpy(ep.actions) if ep.has("actions") else None
            states = gripper_states(ep)
            demos.append(
                Demo(
                    rgb=torch.from_numpy(ep.rgb[()]),
                    actions=actions,
                    states=torch.from_numpy(states),
                    extraneous=ep.extraneous,
                )
            )
    return demos


def state_stats(demos: list[Demo]) -> tuple[torch.Tensor, torch.Tensor]:
    allstates = torch.cat([d.states for d in demos])
    return allstates.mean(0), allstates.std(0).clamp_min(1e-6)

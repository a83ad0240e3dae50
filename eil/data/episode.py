"""A recorded control-loop episode as dataset arrays: what scripted and teleoperated
collection both write."""

from __future__ import annotations

import numpy as np

from eil.data.dataset import EpisodeData
from eil.robots.loop import EpisodeLog


def episode_data(
    log: EpisodeLog,
    action_kind: str,
    metrics: dict,
    attrs: dict,
    object_pos: np.ndarray | None = None,
) -> EpisodeData:
    """What the policy saw at each step, the action taken, and the step's extraneous label
    (``info["extraneous"]``); ``object_pos``: the object's trace, one more row than steps
    (the state the episode ended in), stored as privileged data."""
    steps = log.steps
    act_dtype = np.float32 if action_kind == "continuous" else np.int64
    data = EpisodeData(
        obs={
            "rgb": np.stack([s.obs.rgb for s in steps]),
            "ee_pos": np.stack([s.obs.ee_pos for s in steps]),
            "ee_vel": np.stack([s.obs.ee_vel for s in steps]),
            "joint_pos": np.stack([s.obs.joint_pos for s in steps]),
        },
        actions=np.array([s.action for s in steps], dtype=act_dtype),
        extraneous=np.array([s.info.get("extraneous", False) for s in steps], dtype=bool),
        attrs={
            "success": bool(metrics.get("success", False)),
            "metrics": metrics,
            **{k: _plain(v) for k, v in attrs.items()},
        },
    )
    if object_pos is not None:
        data.privileged["object_pos"] = object_pos[:-1].astype(np.float32)
    return data


def _plain(v):
    return v.tolist() if isinstance(v, np.ndarray) else v

"""The task a robot acts in, declared apart from the robot (as panda-gym splits Robot and Task).

A task scene with ground truth (the sim's, or the sim camera's copy of a real arm's) tells
its callers its ``name``, its privileged ``state()`` (never part of an Observation), the
``episode_attrs`` its last reset placed (recorded with the episode) and the episode
``metrics``. How a scene is built and placed is the backend's business (``eil/sim/tasks.py``).
A robot filming a real scene has no task (``Robot.task`` is None).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np


@dataclass
class TaskState:
    """Privileged task state at one instant (goal, object, orbit)."""

    goal: np.ndarray  # (3,) goal position (Stir: bowl centre at orbit height)
    object_pos: np.ndarray | None = None  # (3,) the object the task moves (Push: the cube)
    extra: dict = field(default_factory=dict)


class Task(ABC):
    """What callers need of a task scene: its state, its episode attributes, its metrics."""

    name = "task"
    # the task config the scene was built from (eil.config's TaskConfig, a pydantic model:
    # a sim scene's), which a dataset of it records; None for a scene without one
    config = None

    def __init__(self) -> None:
        # what the last reset placed (goal, object start, ...); empty before the first
        self.episode_attrs: dict = {}

    @abstractmethod
    def state(self) -> TaskState:
        """The scene's privileged state now."""

    @abstractmethod
    def metrics(self, ee_pos: np.ndarray, object_pos: np.ndarray | None) -> dict:
        """Episode metrics from the gripper trail ``ee_pos`` (T, 3) and the object trace
        ``object_pos`` (T, 3), None for a task without an object; both float64, one row an
        observation (the last row: after the last action)."""


STATE_DIM = 9  # low_level_state's length


def low_level_state(ee_pos: np.ndarray, state: TaskState) -> np.ndarray:
    """(9,) float32: gripper position, goal, and the task's object (zeros without one), in
    the base frame (m): what a state-based baseline (RL, RIL-Co) sees in place of images."""
    obj = np.zeros(3) if state.object_pos is None else state.object_pos
    return np.concatenate([ee_pos, state.goal, obj]).astype(np.float32)

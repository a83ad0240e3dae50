"""The one place an episode becomes task metrics, for every caller of the control loop
(collection, teleoperation, evaluation, deployment).

``TaskTrace`` records the task's object position after the reset and after each step (it is
``run_episode``'s ``on_step``); ``metrics(log)`` then hands the task the episode log's gripper
trail and that object trace, one row per observation. Without a task (a real scene) it
records nothing and the metrics are empty.
"""

from __future__ import annotations

import numpy as np

from eil import EilError
from eil.robots.loop import EpisodeLog, Step
from eil.robots.task import Task


def gripper_trail(log: EpisodeLog) -> np.ndarray:
    """(T + 1, 3) float64: the TCP at each observation an action was taken from, then at the
    final observation."""
    return np.stack([s.obs.ee_pos for s in log.steps] + [log.final_obs.ee_pos]).astype(np.float64)


def object_trace(objects: list) -> np.ndarray | None:
    """(T + 1, 3) from the recorded positions; None for a task without an object (its state
    has no ``object_pos``)."""
    if not objects or objects[0] is None:
        return None
    return np.stack(objects)


class TaskTrace:
    """Records ``task``'s object through one episode: ``start()`` after ``robot.reset``, then
    ``record`` after every step (the ``on_step`` of ``run_episode``); ``metrics(log)`` at
    the end."""

    def __init__(self, task: Task | None):
        self.task = task
        self.objects: list = []

    def start(self) -> None:
        """A new episode: the object where the reset placed it."""
        self.objects = [] if self.task is None else [self.task.state().object_pos]

    def record(self, step: Step | None = None) -> None:
        """The object after a step (the physics does not move between act and observe)."""
        if self.task is not None:
            self.objects.append(self.task.state().object_pos)

    @property
    def object_pos(self) -> np.ndarray | None:
        """The object trace so far (T + 1, 3), None without a task or without an object."""
        return object_trace(self.objects)

    def metrics(self, log: EpisodeLog) -> dict:
        """The task's metrics for ``log`` (the episode this trace recorded); {} without a
        task."""
        if self.task is None:
            return {}
        if len(self.objects) != len(log) + 1:
            raise EilError(
                f"the object trace has {len(self.objects)} positions but the episode "
                f"{len(log) + 1} observations (start() after the reset, record after each step)"
            )
        return self.task.metrics(gripper_trail(log), self.object_pos)

"""The sim camera of the real arm: a PyBullet copy of the task scene, rendered with the Panda
set to the measured joints, so the whole stack runs against franky-sim; its ``task`` is that
scene's, which the robot it films for takes as its own (state, episode attributes, metrics)."""

from __future__ import annotations

import numpy as np

from eil.robots.camera import Camera
from eil.sim.robot import SimRobot
from eil.sim.tasks import SimTask


class SimCamera(Camera):
    """Renders a PyBullet copy of the task scene with the arm set to the measured joints."""

    def __init__(self, task: str = "reach", image_size: int = 84):
        super().__init__(image_size)
        self.sim = SimRobot(task=task, image_size=image_size)

    @property
    def task(self) -> SimTask:
        return self.sim.task

    def start(self) -> None:
        self.sim.connect()

    def reset(self, seed: int | None = None) -> None:
        self.sim.reset(seed=seed)

    def read(self, joints: np.ndarray | None = None) -> np.ndarray:
        if joints is not None:
            self.sim.mirror(joints)
        return self.sim.render()

    def stop(self) -> None:
        self.sim.close()

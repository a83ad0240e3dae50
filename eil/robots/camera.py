"""The camera a robot without one of its own is given (the real Franka): a small interface
that every camera keeps, real (RealSense, ``eil/hw``) or a simulated mirror of the arm
(``eil/sim/mirror.py``).

A camera hands the robot square (S, S, 3) uint8 RGB frames. A camera that films a simulated
task scene (the mirror) also has that scene's ``Task`` (``eil/robots/task.py``), which the
robot it films for takes as its own: its state, episode attributes and metrics; a real
camera has none (``task`` is None)."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from eil import EilError
from eil.robots.task import Task


class CameraError(EilError):
    """The camera is missing, stopped delivering frames or cannot be configured."""


class Camera(ABC):
    # the task this camera's scene runs, None for a real scene
    task: Task | None = None

    def __init__(self, image_size: int = 84):
        self.image_size = image_size

    @abstractmethod
    def start(self) -> None: ...

    @abstractmethod
    def read(self, joints: np.ndarray | None = None) -> np.ndarray:
        """The current (S, S, 3) uint8 frame (``joints``: the measured arm state, which a
        mirroring camera needs; real cameras ignore it)."""

    @abstractmethod
    def stop(self) -> None: ...

    def reset(self, seed: int | None = None) -> None:  # noqa: B027 - most cameras have no scene
        """A new episode (a simulated scene is placed from ``seed``; its ``task`` then holds
        what was placed)."""

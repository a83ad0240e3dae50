"""The Robot contract every backend keeps (DESIGN section 3).

``Robot.act`` is written once here: action -> displacement (``ActionSpace``) -> safety clamp
(``SafetyLimits``) -> Pinocchio IK -> joint-target check -> backend ``_execute``. Backends only
implement how to connect, observe and execute a joint target. A robot that acts in a scene
with ground truth is given its ``Task`` (``eil/robots/task.py``); a real scene has none.
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from eil import EilError
from eil.robots.actions import ActionSpace, Spec
from eil.robots.kinematics import PandaKinematics, default_kinematics
from eil.robots.safety import SafetyLimits
from eil.robots.task import Task


class NotConnected(EilError):
    """A robot method that needs a connection was called before ``connect()``."""


@dataclass
class Observation:
    """All a policy ever sees: image, gripper position/velocity, joints, time."""

    rgb: np.ndarray  # (H, W, 3) uint8
    ee_pos: np.ndarray  # (3,) float32, base frame, metres
    ee_vel: np.ndarray  # (3,) float32, m/s
    joint_pos: np.ndarray  # (7,) float32, rad
    timestamp: float  # seconds since reset


@dataclass
class Applied:
    """What ``act`` actually executed after safety clamping."""

    action: np.ndarray | np.int64  # the action as received
    displacement: np.ndarray  # (3,) requested displacement, metres
    target_pos: np.ndarray  # (3,) TCP target after clamping
    joint_target: np.ndarray  # (7,) joint target sent to the backend
    clamped: bool  # the safety layer changed the target
    info: dict = field(default_factory=dict)


class Robot(ABC):
    """A Panda-like arm with a camera, driven by end-effector displacement actions."""

    name = "robot"

    def __init__(
        self,
        action_space: ActionSpace | None = None,
        safety: SafetyLimits | None = None,
        image_size: int = 84,
        kinematics: PandaKinematics | None = None,
        task: Task | None = None,
    ):
        if not 16 <= int(image_size) <= 1024:
            raise EilError(f"image_size must be in 16..1024, got {image_size}")
        self.action_space = action_space or ActionSpace()
        self.safety = safety or SafetyLimits(max_step_m=max(0.05, self.action_space.step_m))
        self.image_size = int(image_size)
        self.kinematics = kinematics or default_kinematics()
        self._connected = False
        self.dry_run = False  # True: act computes and checks everything but sends nothing
        # the task of the scene this robot acts in, where it has one with ground truth (a
        # sim's, or the scene of a sim camera mirroring a real arm); None for a real scene
        self.task: Task | None = task

    # ---- specs: readable before connect ------------------------------------------------
    @property
    def observation_spec(self) -> dict[str, Spec]:
        s = self.image_size
        return {
            "rgb": Spec((s, s, 3), "uint8", 0, 255),
            "ee_pos": Spec((3,), "float32"),
            "ee_vel": Spec((3,), "float32"),
            "joint_pos": Spec((7,), "float32"),
        }

    @property
    def action_spec(self) -> Spec:
        return self.action_space.spec

    @property
    def camera_view(self) -> dict | None:
        """The simulated camera's pose and lens as plain values (a sim's), which a policy
        trained on sim images must match; None where a real camera films."""
        return None

    @property
    def episode_attrs(self) -> dict:
        """What the last reset placed (the task's goal, object start, ...), recorded with
        the episode; {} without a task."""
        return {} if self.task is None else self.task.episode_attrs

    # ---- lifecycle ---------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._connected

    def connect(self) -> Robot:
        if not self._connected:
            self._connect()
            self._connected = True
        return self

    def close(self) -> None:
        if self._connected:
            self._connected = False
            self._close()

    def __enter__(self) -> Robot:
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # a dropped robot must not keep a simulator or a socket open
        with contextlib.suppress(Exception):
            self.close()

    def _require(self) -> None:
        if not self._connected:
            raise NotConnected(f"{self.name} robot is not connected; call connect() first")

    def reset(self, seed: int | None = None) -> Observation:
        """Move to the home pose (a sim also re-samples its task scene from ``seed``);
        returns the first observation."""
        self._require()
        self._reset(seed)
        return self.observe()

    def observe(self) -> Observation:
        self._require()
        return self._observe()

    # ---- the one action pipeline -------------------------------------------------------
    def act(self, action) -> Applied:
        """Execute ``action``; raises (and sends nothing) if it is malformed or unsafe."""
        self._require()
        displacement = self.action_space.to_displacement(action)
        q = self._measured_joints()
        current = self.kinematics.fk(q)
        target, clamped = self.safety.clamp_target(current, current + displacement)
        q_target = self.kinematics.ik(target, q)
        self.safety.check_joint_target(q, q_target, self.kinematics.lower, self.kinematics.upper)
        info = {"dry_run": True} if self.dry_run else (self._execute(q_target) or {})
        return Applied(action, displacement, target, q_target, clamped, info)

    # ---- backend hooks -----------------------------------------------------------------
    @abstractmethod
    def _connect(self) -> None: ...

    @abstractmethod
    def _close(self) -> None: ...

    @abstractmethod
    def _reset(self, seed: int | None) -> None: ...

    @abstractmethod
    def _observe(self) -> Observation: ...

    @abstractmethod
    def _measured_joints(self) -> np.ndarray:
        """Current joint angles (7,), float64."""

    @abstractmethod
    def _execute(self, q_target: np.ndarray) -> dict | None:
        """Drive the arm to ``q_target`` for one control period."""

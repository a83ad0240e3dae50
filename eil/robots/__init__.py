"""The hardware abstraction: Robot interface, action spaces, kinematics, safety, registry,
the task interface and the one place an episode becomes task metrics (``TaskTrace``).

Imports no backend; ``make_robot`` imports one by name when asked.
"""

from eil.robots.actions import DISCRETE_MOVES, ActionError, ActionSpace, Spec
from eil.robots.base import Applied, NotConnected, Observation, Robot
from eil.robots.kinematics import IKError, PandaKinematics
from eil.robots.registry import available_robots, make_robot, register_backend
from eil.robots.safety import SafetyLimits, UnsafeCommand
from eil.robots.task import Task, TaskState
from eil.robots.trace import TaskTrace

__all__ = [
    "DISCRETE_MOVES",
    "ActionError",
    "ActionSpace",
    "Applied",
    "IKError",
    "NotConnected",
    "Observation",
    "PandaKinematics",
    "Robot",
    "SafetyLimits",
    "Spec",
    "Task",
    "TaskState",
    "TaskTrace",
    "UnsafeCommand",
    "available_robots",
    "make_robot",
    "register_backend",
]

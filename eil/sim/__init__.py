"""PyBullet backend; importing it registers robot ``"sim"``."""

from eil.robots.registry import register_backend
from eil.sim.robot import SimRobot

register_backend("sim", SimRobot)

__all__ = ["SimRobot"]

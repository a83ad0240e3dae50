"""The real arm: a Franka backend on franky and cameras (RealSense, or the sim mirror)."""

from eil.hw.franka import FrankaRobot
from eil.robots.registry import register_backend

register_backend("franka", FrankaRobot)

__all__ = ["FrankaRobot"]

"""Cameras by name for the real arm: the RealSense (``eil/hw``) or the sim mirror
(``eil/sim``)."""

from __future__ import annotations

from eil import EilError
from eil.hw.camera import RealSenseCamera
from eil.robots.camera import Camera


def make_camera(name: str, task: str, image_size: int, **kw) -> Camera:
    if name == "sim":
        from eil.sim.mirror import SimCamera  # pybullet (and its banner) only when asked for

        return SimCamera(task, image_size)
    if name == "realsense":
        return RealSenseCamera(image_size, **kw)
    raise EilError(f"unknown camera {name!r} (choose realsense or sim)")

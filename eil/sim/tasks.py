"""Reach, Push and Stir (paper section 4.1): scene objects, reset distributions, metrics.

Each is a ``Task`` of the robot core (``eil/robots/task.py``) that also builds its bodies in
a PyBullet client and places them per episode (``SimTask``); ``make_task`` makes one from a
task config. Scripted experts live in ``experts.py``; they read the privileged state
(``TaskState``), which a policy never sees.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from eil.config import (
    GoalTaskConfig,
    PushConfig,
    ReachConfig,
    StirConfig,
    TaskConfig,
    load_task_config,
)
from eil.robots.task import Task, TaskState


def goal_metrics(d: np.ndarray, config: GoalTaskConfig) -> dict:
    """Reach and Push metrics from distances to the goal (T,): success (``success_at``:
    reached at any step, or at the last), both readings, the minimum and the final distance."""
    threshold = config.success_threshold_m
    reached, final = bool(d.min() < threshold), bool(d[-1] < threshold)
    return {
        "success": reached if config.success_at == "reached" else final,
        "reached": reached,
        "success_final": final,
        "min_distance": float(d.min()),
        "final_distance": float(d[-1]),
    }


class SimTask(Task):
    """A task scene in a PyBullet client: ``build`` once per simulator, ``reset`` per
    episode (which sets ``episode_attrs``)."""

    # the arm moves a body of the scene (the sim camera of the real arm then drives its arm
    # through the physics: SimRobot.mirror)
    moves_objects = False

    def __init__(self, config: TaskConfig):
        super().__init__()
        self.config = config
        self.client = None
        self.goal = np.zeros(3)

    @property
    def centre(self) -> np.ndarray:
        return np.array(self.config.centre, dtype=np.float64)

    def _visual_body(self, shape: int, position, rgba, **kw) -> int:
        c = self.client
        vis = c.createVisualShape(shape, rgbaColor=rgba, **kw)
        return c.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=position)

    @abstractmethod
    def build(self, client) -> None:
        """Create the task's bodies once per simulator."""

    def reset(self, rng: np.random.Generator) -> None:
        """Place goal/objects from ``rng``; ``episode_attrs`` then says what was placed."""
        self.episode_attrs = self._place(rng)

    @abstractmethod
    def _place(self, rng: np.random.Generator) -> dict:
        """Place goal/objects; the per-episode attributes."""

    def state(self) -> TaskState:
        return TaskState(goal=self.goal.copy())

    @abstractmethod
    def distances(self, ee_pos: np.ndarray, object_pos: np.ndarray | None) -> np.ndarray:
        """The distance (T,) each frame is judged by, in metres: what ``min_distance`` of
        ``metrics`` is the least of (arguments as ``metrics`` takes them)."""

    def object_position(self) -> np.ndarray | None:
        return None


class Reach(SimTask):
    name = "reach"
    config: ReachConfig

    def build(self, client) -> None:
        self.client = client
        self.marker = self._visual_body(
            client.GEOM_SPHERE, [0, 0, -1], [0.9, 0.1, 0.1, 1], radius=self.config.goal_radius_m
        )
        self.footprint = None
        if self.config.goal_footprint_radius_m > 0:
            self.footprint = self._visual_body(
                client.GEOM_CYLINDER,
                [0, 0, -1],
                [0.45, 0.05, 0.05, 1],
                radius=self.config.goal_footprint_radius_m,
                length=0.002,
            )

    def _place(self, rng):
        cfg = self.config
        self.goal = self.centre + rng.uniform(cfg.goal_low, cfg.goal_high)
        self.client.resetBasePositionAndOrientation(self.marker, self.goal, [0, 0, 0, 1])
        if self.footprint is not None:
            below = [self.goal[0], self.goal[1], self.centre[2] + 0.001]
            self.client.resetBasePositionAndOrientation(self.footprint, below, [0, 0, 0, 1])
        return {"goal": self.goal.copy()}

    def distances(self, ee_pos, object_pos):
        return np.linalg.norm(ee_pos - self.goal, axis=1)

    def metrics(self, ee_pos, object_pos):
        return goal_metrics(self.distances(ee_pos, object_pos), self.config)


class Push(SimTask):
    name = "push"
    config: PushConfig
    moves_objects = True

    def build(self, client) -> None:
        self.client = client
        cfg = self.config
        h = cfg.cube_size_m / 2
        col = client.createCollisionShape(client.GEOM_BOX, halfExtents=[h, h, h])
        vis = client.createVisualShape(
            client.GEOM_BOX, halfExtents=[h, h, h], rgbaColor=[0.1, 0.3, 0.9, 1]
        )
        self.cube = client.createMultiBody(cfg.cube_mass_kg, col, vis, [0, 0, h])
        client.changeDynamics(self.cube, -1, lateralFriction=cfg.friction, spinningFriction=0.001)
        self.marker = self._visual_body(
            client.GEOM_CYLINDER, [0, 0, -1], [0.1, 0.8, 0.2, 1], radius=h * 1.2, length=0.002
        )

    def _place(self, rng):
        cfg = self.config
        h = cfg.cube_size_m / 2
        while True:  # rejection sampling: goal not on top of the object
            obj = rng.uniform(-cfg.object_range_m, cfg.object_range_m, size=2)
            goal = rng.uniform(-cfg.goal_range_m, cfg.goal_range_m, size=2)
            if np.linalg.norm(obj - goal) >= cfg.min_object_goal_m:
                break
        self.object_start = self.centre + np.array([obj[0], obj[1], h])
        self.goal = self.centre + np.array([goal[0], goal[1], h])
        c = self.client
        c.resetBasePositionAndOrientation(self.cube, self.object_start, [0, 0, 0, 1])
        c.resetBaseVelocity(self.cube, [0, 0, 0], [0, 0, 0])
        c.resetBasePositionAndOrientation(self.marker, self.goal - [0, 0, h - 0.001], [0, 0, 0, 1])
        return {"goal": self.goal.copy(), "object_start": self.object_start.copy()}

    def object_position(self):
        pos, _ = self.client.getBasePositionAndOrientation(self.cube)
        return np.array(pos)

    def state(self):
        return TaskState(goal=self.goal.copy(), object_pos=self.object_position())

    def distances(self, ee_pos, object_pos):
        # on the table plane, as the task is judged: a cube tipped or lifted is no farther
        return np.linalg.norm(object_pos[:, :2] - self.goal[:2], axis=1)

    def metrics(self, ee_pos, object_pos):
        return goal_metrics(self.distances(ee_pos, object_pos), self.config)


class Stir(SimTask):
    """Circle the bowl centre at ``orbit_radius_m``; the metric is the deviation from it."""

    name = "stir"
    config: StirConfig

    def build(self, client) -> None:
        self.client = client
        cfg = self.config
        self.bowl = self._visual_body(
            client.GEOM_CYLINDER,
            [0, 0, -1],
            [0.85, 0.85, 0.8, 1],
            radius=cfg.bowl_radius_m,
            length=0.004,
        )
        self.rim = self._visual_body(
            client.GEOM_CYLINDER,
            [0, 0, -1],
            [0.45, 0.3, 0.2, 1],
            radius=cfg.bowl_radius_m + 0.012,
            length=0.002,
        )
        self.start_angle = 0.0

    def _place(self, rng):
        cfg = self.config
        xy = rng.uniform(-cfg.bowl_range_m, cfg.bowl_range_m, size=2)
        self.goal = self.centre + np.array([xy[0], xy[1], cfg.orbit_height_m])
        self.start_angle = float(rng.uniform(*cfg.start_angle_rad))
        base = np.array([self.goal[0], self.goal[1], 0.0])
        self.client.resetBasePositionAndOrientation(self.bowl, base + [0, 0, 0.002], [0, 0, 0, 1])
        self.client.resetBasePositionAndOrientation(self.rim, base + [0, 0, 0.001], [0, 0, 0, 1])
        return {"goal": self.goal.copy(), "start_angle": self.start_angle}

    def state(self):
        return TaskState(goal=self.goal.copy(), extra={"start_angle": self.start_angle})

    def orbit_point(self, angle: float) -> np.ndarray:
        r = self.config.orbit_radius_m
        return self.goal + np.array([r * np.cos(angle), r * np.sin(angle), 0.0])

    def distances(self, ee_pos, object_pos):
        # to the orbit circle (radial and height error), not to the bowl's centre
        rel = ee_pos - self.goal
        radial = np.linalg.norm(rel[:, :2], axis=1) - self.config.orbit_radius_m
        return np.hypot(radial, rel[:, 2])

    def metrics(self, ee_pos, object_pos):
        cfg = self.config
        dev = self.distances(ee_pos, object_pos)
        inside = np.flatnonzero(dev < cfg.entry_tolerance_m)
        if inside.size == 0:
            return {
                "success": False,
                "deviation": float(dev.mean()),
                "swept_rad": 0.0,
                "min_distance": float(dev.min()),
            }
        after = slice(int(inside[0]), None)
        rel = ee_pos[after, :2] - self.goal[:2]
        angles = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
        swept = float(angles[-1] - angles[0])  # counter-clockwise is the task direction
        deviation = float(dev[after].mean())
        return {
            "success": bool(deviation < cfg.success_threshold_m and swept >= cfg.min_swept_rad),
            "deviation": deviation,
            "swept_rad": swept,
            "min_distance": float(dev.min()),
        }


TASKS: dict[str, type[SimTask]] = {"reach": Reach, "push": Push, "stir": Stir}


def make_task(task: str | TaskConfig) -> SimTask:
    """The sim task for a task config (a name: its default config), not yet built."""
    config = task if isinstance(task, TaskConfig) else load_task_config(task)
    return TASKS[config.name](config)

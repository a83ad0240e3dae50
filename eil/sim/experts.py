"""Scripted experts for Reach/Push/Stir and extraneous-segment injection.

An expert maps privileged task state to a desired TCP displacement; ``ActionSpace``
turns that into an action of either space, so one expert serves both. ``Demonstrator``
runs the expert for ``episode_steps`` expert steps and inserts extraneous segments
(away to a random point, then back), labelling every frame they produce.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from eil.config import ExtraneousConfig
from eil.robots.actions import ActionSpace
from eil.robots.task import TaskState
from eil.sim.robot import SimRobot
from eil.sim.tasks import Push, Reach, SimTask, Stir


def _limit(d: np.ndarray, max_norm: float) -> np.ndarray:
    n = float(np.linalg.norm(d))
    return d if n <= max_norm else d * (max_norm / n)


class Expert(ABC):
    """Desired displacement (3,) from the TCP position and the task state."""

    def __init__(self, task: SimTask, space: ActionSpace):
        self.task = task
        self.space = space
        self.max_step = min(task.config.expert_max_step_m, space.step_m)

    def reset(self) -> None:  # noqa: B027 - optional hook, most experts are stateless
        """Forget per-episode progress."""

    @abstractmethod
    def displacement(self, ee: np.ndarray, state: TaskState) -> np.ndarray: ...


class ReachExpert(Expert):
    """Proportional: each step covers the same fraction of the remaining way, chosen so that
    1 % of it is left at ``arrive_fraction`` of the episode. It does not dash there and idle
    (a demo that idles at the goal for 40 of its 50 steps has nothing to align), and, unlike
    pacing by the steps left, its action depends on what the camera sees alone, so a policy
    can imitate it. Discrete moves go straight there."""

    def reset(self):
        cfg = self.task.config
        arrive = max(1, round(cfg.arrive_fraction * cfg.episode_steps))
        self.gain = 1.0 - 0.01 ** (1.0 / arrive)

    def displacement(self, ee, state):
        step = state.goal - ee
        if self.space.kind == "continuous":
            step = self.gain * step
        return _limit(step, self.max_step)


class PushExpert(Expert):
    """Get behind the cube on the line towards the goal, descend, push along the line.

    When the cube drifts off the line while it is pushed, continuous actions take the gripper
    round it at push height (99 of 100 demos push in one bout); discrete axis moves cannot
    follow that circle, so they rise, go round above the cube and come down again.
    With discrete actions the push goes along one base axis at a time (the larger offset
    first, kept until it is done), since axis moves cannot follow a diagonal line.
    """

    def reset(self):
        self.axis = None
        # a discrete push moves the cube a whole step at ~0.5 m/s and it slides on after
        # contact ends: stop that much early
        cfg = self.task.config
        self.done_m = 0.012 if self.space.kind == "continuous" else cfg.discrete_stop_m

    def _push_direction(self, delta: np.ndarray) -> np.ndarray:
        if self.space.kind == "continuous":
            return delta
        if self.axis is None or abs(delta[self.axis]) < self.done_m:
            self.axis = int(np.argmax(np.abs(delta)))
        return np.where(np.arange(2) == self.axis, delta, 0.0)

    def displacement(self, ee, state):
        cfg = self.task.config
        half = cfg.cube_size_m / 2
        obj = state.object_pos[:2]
        delta = self._push_direction(state.goal[:2] - obj)
        dist = float(np.linalg.norm(delta))
        rel = ee[:2] - obj
        h, safe_z = cfg.push_height_m, cfg.cube_size_m + 0.04
        if dist < self.done_m:  # done: back off the cube (lifting in contact drags it),
            # rise to the clearance height and hold there (rising further would look like
            # the upward extraneous excursions)
            if ee[2] < cfg.cube_size_m + 0.01 and np.linalg.norm(rel) < half + 0.035:
                away = rel / max(float(np.linalg.norm(rel)), 1e-6)
                return np.array([*(away * 0.012), 0.004])
            return np.array([0.0, 0.0, float(np.clip(safe_z - ee[2], 0.0, self.max_step))])
        u = delta / dist
        along = float(rel @ u)  # negative when the TCP is behind the cube
        lateral = float(np.linalg.norm(rel - along * u))
        on_line = lateral < cfg.line_tolerance_m
        if on_line and along < -half and ee[2] < h + 0.012:  # push, steering onto the line
            target = obj + u * (along + min(cfg.push_speed_m, 0.5 * dist))
            return _limit(np.array([*(target - ee[:2]), h - ee[2]]), self.max_step)
        if on_line and along < -(half + 0.02):  # clear of the cube: descend onto the line
            target = obj + u * along
            return _limit(np.array([*(target - ee[:2]), h - ee[2]]), self.max_step)
        if ee[2] < h + 0.012 and self.space.kind == "continuous":  # go round at push height
            return self._round_the_cube(ee, obj, u, h)
        if ee[2] < safe_z - 0.01 and np.linalg.norm(rel) < half + 0.05:  # clear the cube first
            return np.array([0.0, 0.0, min(self.max_step, safe_z - ee[2])])
        behind = obj - u * (half + 0.03)
        return _limit(np.array([*(behind - ee[:2]), safe_z - ee[2]]), self.max_step)

    def _round_the_cube(self, ee, obj, u, h):
        """Back behind the cube without rising: out to a circle round it, along the circle to
        the side facing away from the goal (rising and coming down again made demos push in
        a different number of bouts, each like an upward excursion)."""
        radius = self.task.config.cube_size_m / 2 + 0.035
        rel = ee[:2] - obj
        r = float(np.linalg.norm(rel))
        if r < radius - 0.005:  # too close to go round: straight out first
            target = obj + rel / max(r, 1e-6) * radius
        else:
            angle = np.arctan2(rel[1], rel[0])
            turn = (np.arctan2(-u[1], -u[0]) - angle + np.pi) % (2 * np.pi) - np.pi
            angle += np.sign(turn) * min(abs(turn), self.max_step / radius)
            target = obj + radius * np.array([np.cos(angle), np.sin(angle)])
        return _limit(np.array([*(target - ee[:2]), h - ee[2]]), self.max_step)


class StirExpert(Expert):
    """Move to the orbit at the task's start angle, then advance ``angular_step_rad`` a step."""

    def reset(self):
        self.angle = None

    def displacement(self, ee, state):
        task: Stir = self.task
        cfg = task.config
        if self.angle is None:
            start = task.orbit_point(state.extra["start_angle"])
            if np.linalg.norm(start - ee) > cfg.entry_tolerance_m / 2:
                return _limit(start - ee, self.max_step)
            self.angle = state.extra["start_angle"]
        self.angle += cfg.angular_step_rad
        return _limit(task.orbit_point(self.angle) - ee, self.max_step)


EXPERTS = {Reach: ReachExpert, Push: PushExpert, Stir: StirExpert}


def make_expert(task: SimTask, space: ActionSpace) -> Expert:
    return EXPERTS[type(task)](task, space)


def excursion_point(
    task: SimTask,
    ee: np.ndarray,
    rng: np.random.Generator,
    reach_m: float,
    low: np.ndarray,
    high: np.ndarray,
) -> np.ndarray:
    """Where an extraneous segment goes: away from the expert's path (Reach/Push) or out of
    the bowl towards a random point (Stir); inside the workspace box with a 2 cm margin."""
    if isinstance(task, Stir):
        angle = rng.uniform(-np.pi, np.pi)
        radius = task.config.bowl_radius_m + rng.uniform(0.05, 0.12)
        point = task.goal + np.array(
            [radius * np.cos(angle), radius * np.sin(angle), rng.uniform(0.08, 0.2)]
        )
    else:
        direction = rng.normal(size=3)
        direction[2] = abs(direction[2]) + (1.5 if isinstance(task, Push) else 0.2)
        direction /= np.linalg.norm(direction)
        point = ee + direction * reach_m * rng.uniform(0.6, 1.0)
    return np.clip(point, low + 0.02, high - 0.02)


class Demonstrator:
    """The collection policy: expert plus injected extraneous segments.

    Call ``reset(rng)`` after ``robot.reset``; then ``__call__(obs)`` gives ``(action, info)``
    with ``info["extraneous"]`` the ground-truth label, or ``(None, {})`` when the expert has
    taken its ``episode_steps`` steps.
    """

    def __init__(self, robot: SimRobot, extraneous: ExtraneousConfig | None):
        self.robot = robot
        self.space: ActionSpace = robot.action_space
        self.task = robot.task
        self.expert = make_expert(self.task, self.space)
        self.extraneous = extraneous
        self.episode_steps = robot.task_config.episode_steps
        self.low = np.array(robot.safety.workspace_low)
        self.high = np.array(robot.safety.workspace_high)

    @property
    def max_steps(self) -> int:
        """Upper bound on an episode's length (expert steps plus every segment)."""
        cfg = self.extraneous
        if cfg is None:
            return self.episode_steps
        return self.episode_steps + cfg.count * (
            cfg.away_steps + cfg.back_steps + self.SETTLE_STEPS
        )

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.expert.reset()
        self.expert_steps = 0
        self.segment: dict | None = None
        self.starts = self._plan(rng)

    def _plan(self, rng) -> list[int]:
        cfg = self.extraneous
        if cfg is None or cfg.count == 0:
            return []
        lo, hi = cfg.start[0], min(cfg.start[1], self.episode_steps - 1)
        starts: list[int] = []
        for _ in range(1000):
            if len(starts) == cfg.count:
                break
            s = int(rng.integers(lo, hi + 1))
            if all(abs(s - t) > cfg.min_gap for t in starts):
                starts.append(s)
        return sorted(starts)

    def __call__(self, obs):
        state = self.task.state()
        ee = obs.ee_pos.astype(np.float64)
        if self.segment is None and self.starts and self.starts[0] == self.expert_steps:
            self.starts.pop(0)
            cfg = self.extraneous
            reach = cfg.away_steps * self.expert.max_step
            point = excursion_point(self.task, ee, self.rng, reach, self.low, self.high)
            self.segment = {
                "home": ee.copy(),
                "point": point,
                "away": cfg.away_steps,
                "back": cfg.back_steps,
            }
        if self.segment is not None:
            action = self._segment_step(ee)
            if action is not None:
                return action, {"extraneous": True}
        if self.expert_steps >= self.episode_steps:
            return None, {}
        self.expert_steps += 1
        d = self.expert.displacement(ee, state)
        return self.space.from_displacement(d), {"extraneous": False}

    SETTLE_STEPS = 4  # extra return steps allowed when the arm lags behind the back leg

    def _segment_step(self, ee):
        """Next action of the current segment: ``away`` steps towards the excursion point,
        then back to where it left (``back`` steps, plus up to SETTLE_STEPS while the arm
        is still off by more than a tolerance); None when the segment is over."""
        seg = self.segment
        tol = self.space.step_m / 2 if self.space.kind == "discrete" else 0.004
        if seg["away"] > 0:
            seg["away"] -= 1
            goal, remaining = seg["point"], seg["away"] + 1
        elif seg["back"] > -self.SETTLE_STEPS and np.abs(seg["home"] - ee).max() > tol:
            seg["back"] -= 1
            goal, remaining = seg["home"], max(seg["back"] + 1, 1)
        else:
            self.segment = None
            return None
        step = goal - ee
        if self.space.kind == "continuous":
            step = step / remaining  # spread the leg so it ends on its last step
        return self.space.from_displacement(_limit(step, self.space.step_m))

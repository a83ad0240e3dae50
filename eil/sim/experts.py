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
from eil.robots.base import Robot
from eil.robots.task import TaskState
from eil.sim.tasks import Push, Reach, SimTask, Stir


def _limit(d: np.ndarray, max_norm: float) -> np.ndarray:
    n = float(np.linalg.norm(d))
    return d if n <= max_norm else d * (max_norm / n)


def _axis_move(offset: np.ndarray, step_m: float, order: tuple[int, ...]) -> np.ndarray | None:
    """One whole discrete move along the first axis of ``order`` whose offset is over half a
    move (None when no move brings it closer). A fixed order, not the largest offset: that
    one flips between two axes from frame to frame whenever their offsets are alike (a
    staircase), and frames that look the same then call for different moves."""
    for axis in order:
        if abs(offset[axis]) > step_m / 2:
            move = np.zeros(3)
            move[axis] = np.copysign(step_m, offset[axis])
            return move
    return None


def _ramp(x: float, zero_at: float, one_at: float) -> float:
    """0 at ``zero_at``, 1 at ``one_at``, linear between and flat beyond (either order)."""
    return float(np.clip((x - zero_at) / (one_at - zero_at), 0.0, 1.0))


class Expert(ABC):
    """Desired displacement (3,) from the TCP position and the task state."""

    def __init__(self, task: SimTask, space: ActionSpace):
        self.task = task
        self.space = space
        self.max_step = min(task.config.expert_max_step_m, space.step_m)

    # True once the task is done and the expert would only hold still (Push: the cube is
    # home); Reach and Stir have no end before their time is up
    done = False

    def reset(self) -> None:  # noqa: B027 - optional hook, most experts are stateless
        """Forget per-episode progress."""

    @abstractmethod
    def displacement(self, ee: np.ndarray, state: TaskState) -> np.ndarray: ...


class ReachExpert(Expert):
    """Proportional: each step covers the same fraction of the remaining way, chosen so that
    1 % of it is left at ``arrive_fraction`` of the episode. It does not dash there and idle
    (a demo that idles at the goal for 40 of its 50 steps has nothing to align), and, unlike
    pacing by the steps left, its action depends on what the camera sees alone, so a policy
    can imitate it.

    Discrete moves go there one axis at a time, in the order ``AXIS_ORDER``: y (across the
    image), then x, then z, when the gripper is right above or below the goal: the goal's
    sphere is drawn large enough (``ReachConfig.goal_radius_m``) that the gripper does not
    hide it there. With a smaller sphere, which it hid, the other orders were cloned worse
    than this one: the Oracle from seed 1's 40 perfect demos succeeded in 83.3 % with this
    one, 57.3 % with z first (it cannot tell where to stop rising or falling) and 64.7 %
    with x, z, y (docs/results.md). Once no move brings it closer it is done (a discrete
    demo ends there: the six moves have no "stay", and an expert that steps to and fro about
    the goal for the rest of its time fills most of a demo with moves no image can tell
    apart).
    """

    AXIS_ORDER = (1, 0, 2)

    def reset(self):
        cfg = self.task.config
        arrive = max(1, round(cfg.arrive_fraction * cfg.episode_steps))
        self.gain = 1.0 - 0.01 ** (1.0 / arrive)
        self.done = False

    def displacement(self, ee, state):
        step = state.goal - ee
        if self.space.kind == "continuous":
            return _limit(self.gain * step, self.max_step)
        move = _axis_move(step, self.space.step_m, self.AXIS_ORDER)
        self.done = move is None
        return np.zeros(3) if move is None else move


class PushExpert(Expert):
    """Get behind the cube on the line towards the goal, come down, push along the line.

    Continuous actions follow one field over (gripper, cube, goal), the same sequence of
    phases in every demo: the gripper heads for a point ``PRE_PUSH_M`` behind the cube's back
    face at clearance height, and comes down as it gets near that point (or is already in
    the corridor behind the cube); down there it pushes ``push_speed_m`` a step, steering
    back onto the line. How high it flies and whether it pushes change gradually with where
    the gripper stands, so the frames either side of a change look alike and call for alike
    actions (the earlier expert switched sharply between phases, and a clone blended them).
    Once the cube is within ``DONE_M`` of the goal it is done (and would hold still); the
    demonstrator ends the demo there. An MLP cloned from the privileged state of 36 demos
    succeeds in 50 % of 30 scenes with the earlier expert, 67 % with this field and 77 % once
    demos end when done.

    Discrete axis moves cannot follow that field; they push along one base axis at a time,
    x until the cube is within ``discrete_stop_m`` of the goal along it, then y (then the
    larger, while it is still that far from the goal overall). To get behind the cube they
    go at clearance height along the push axis first, then across onto the cube's line, and
    come down once within half a move of it (the best the moves allow). Every move depends
    on where the gripper, cube and goal stand alone, so the same scene calls for the same
    move whatever came before. Along first, because across first the gripper flies along the
    line over the cube and pushes back along it, coming back to where it was: a return
    (eil/align/returns.py), which no rule on the gripper's path tells from an excursion.
    Down within half a move, not the 2 cm line tolerance, so that it pushes the cube near
    its centre and does not turn it off the line (it still rises and starts again where the
    arm drifts off the line while pushing). The state clone of
    ``scripts/discrete_push_study.py`` (40 perfect demos, MLP on privileged state) succeeds
    in 88.0 % of 150 scenes, 97.3 % with mirrored demos (75.3 / 88.0 % across first;
    docs/measured/discrete-push-study.md).
    """

    PRE_PUSH_M = 0.025  # the approach point: this far behind the cube's back face
    DONE_M = 0.012
    AXIS_ORDER = (0, 1)

    def reset(self):
        self.done = False
        cfg = self.task.config
        self.half, self.push_z = cfg.cube_size_m / 2, cfg.push_height_m
        self.safe_z = cfg.cube_size_m + 0.04  # clearance height, over the cube
        # a discrete push moves the cube a whole step at ~0.5 m/s and it slides on after
        # contact ends: stop that much early
        self.discrete_done_m = cfg.discrete_stop_m

    def displacement(self, ee, state):
        if self.space.kind == "continuous":
            return self._field(ee, state)
        return self._axis_push(ee, state)

    def _field(self, ee, state):
        cfg = self.task.config
        half, h, safe_z = self.half, self.push_z, self.safe_z
        obj = state.object_pos[:2]
        delta = state.goal[:2] - obj
        dist = float(np.linalg.norm(delta))
        if self.done or dist < self.DONE_M:
            self.done = True  # kept: the cube is home, and nudging it again moves it away
            return np.zeros(3)
        u = delta / dist
        rel = ee[:2] - obj
        along = float(rel @ u)  # negative when the TCP is behind the cube
        lateral = float(np.linalg.norm(rel - along * u))
        to_pre = float(np.linalg.norm(rel + u * (half + self.PRE_PUSH_M)))
        near_pre = _ramp(to_pre, 0.03, 0.01)
        # behind the back face (in contact counts) and within 2 cm of the line
        corridor = _ramp(-along - half, -0.005, 0.005) * _ramp(lateral, 0.035, 0.02)
        z = safe_z - (safe_z - h) * max(near_pre, corridor)
        pushing = _ramp(ee[2], h + 0.015, h + 0.005) * corridor
        push_along = along + min(cfg.push_speed_m, 0.5 * dist)
        target = obj + u * ((1 - pushing) * -(half + self.PRE_PUSH_M) + pushing * push_along)
        return _limit(np.array([*(target - ee[:2]), z - ee[2]]), self.max_step)

    @classmethod
    def push_axis(cls, delta: np.ndarray, stop_m: float) -> int | None:
        """The base axis a discrete push goes along, for the cube's offset ``delta`` (2,) to
        the goal: the first of ``AXIS_ORDER`` still ``stop_m`` or more off, else the larger
        while the cube is that far off overall; None once it is home."""
        axis = next((a for a in cls.AXIS_ORDER if abs(delta[a]) >= stop_m), None)
        if axis is None and np.linalg.norm(delta) >= stop_m:  # under it along each, not overall
            axis = int(np.argmax(np.abs(delta)))
        return axis

    def _axis_push(self, ee, state):
        cfg = self.task.config
        half, h, safe_z, step = self.half, self.push_z, self.safe_z, self.space.step_m
        obj = state.object_pos[:2]
        delta = state.goal[:2] - obj
        rel = ee[:2] - obj
        low = ee[2] < h + 0.012
        near = float(np.linalg.norm(rel)) < half + 0.035
        stop = self.discrete_done_m
        axis = self.push_axis(delta, stop)
        if axis is None:  # done: back off the cube (lifting in contact drags it), rise to the
            # clearance height, and the demo ends
            if ee[2] < cfg.cube_size_m + 0.01 and near:
                away = rel / max(float(np.linalg.norm(rel)), 1e-6)
                return np.array([*(away * 0.012), 0.004])
            self.done = ee[2] >= safe_z - step / 2
            return np.array([0.0, 0.0, step])
        u = np.zeros(2)
        u[axis] = np.sign(delta[axis])
        along, lateral = float(rel @ u), abs(float(rel[1 - axis]))
        on_line = lateral <= min(cfg.line_tolerance_m, step / 2)
        if on_line and along < -(half + 0.02) and not low:
            return np.array([0.0, 0.0, -step])  # over the line, clear of the cube: come down
        if lateral < cfg.line_tolerance_m and along < -half and low:
            return np.array([*u, 0.0]) * step  # push
        if ee[2] < safe_z - step / 2 and near:
            return np.array([0.0, 0.0, step])  # clear the cube first
        behind = obj - u * (half + 0.05)  # past "near" even a half move off
        offset = np.array([*(behind - ee[:2]), safe_z - ee[2]])
        move = _axis_move(offset, step, (2, axis, 1 - axis))
        return np.array([0.0, 0.0, -step]) if move is None else move


class StirExpert(Expert):
    """Move to the orbit at the task's start angle, then advance ``angular_step_rad`` a step.

    Discrete moves (longer than a continuous step's arc) enter the same way one axis at a
    time (``ReachExpert.AXIS_ORDER``), then make for the orbit point one move ahead of where
    the gripper stands: what each move is depends on the gripper's place on the orbit
    alone, which the image shows, not on a count of steps taken, which it does not.
    """

    def reset(self):
        self.angle = None

    def displacement(self, ee, state):
        task: Stir = self.task
        cfg = task.config
        start = task.orbit_point(state.extra["start_angle"])
        if self.space.kind == "discrete":
            return self._discrete(ee, state, start)
        if self.angle is None:
            if np.linalg.norm(start - ee) > cfg.entry_tolerance_m / 2:
                return _limit(start - ee, self.max_step)
            self.angle = state.extra["start_angle"]
        self.angle += cfg.angular_step_rad
        return _limit(task.orbit_point(self.angle) - ee, self.max_step)

    def _discrete(self, ee, state, start):
        step = self.space.step_m
        if self.angle is None:
            move = _axis_move(start - ee, step, ReachExpert.AXIS_ORDER)
            if move is not None:
                return move
            self.angle = state.extra["start_angle"]
        rel = ee - state.goal
        here = float(np.arctan2(rel[1], rel[0]))
        ahead = self.task.orbit_point(here + step / self.task.config.orbit_radius_m)
        return ahead - ee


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
    """Where an extraneous segment goes, inside the workspace box with a 2 cm margin. Reach
    and Push, whose demos leave their way there and come back (paper 4.1.1): 60 to 100 % of
    ``reach_m`` from the gripper in a random direction that never points down (Push: steeply
    up, off the table); Reach's may point along the way to the goal, and the segment then
    overshoots or backs up on the way instead of leaving it sideways. Stir: a random point
    outside the bowl's rim and above it."""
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
    taken its ``episode_steps`` steps or is done (``Expert.done``).
    """

    def __init__(self, robot: Robot, extraneous: ExtraneousConfig | None):
        self.robot = robot
        self.space: ActionSpace = robot.action_space
        self.task = robot.task
        self.expert = make_expert(self.task, self.space)
        self.extraneous = extraneous
        self.episode_steps = self.task.config.episode_steps
        self.low = np.array(robot.safety.workspace_low)
        self.high = np.array(robot.safety.workspace_high)

    @property
    def max_steps(self) -> int:
        """Upper bound on an episode's length (expert steps plus every segment)."""
        cfg = self.extraneous
        if cfg is None:
            return self.episode_steps
        return self.episode_steps + cfg.count * (sum(cfg.legs(self.space.kind)) + self.SETTLE_STEPS)

    def reset(self, rng: np.random.Generator, task_steps: int | None = None) -> None:
        """Start a demo. ``task_steps``: how many steps the expert alone takes in this scene
        (``expert_steps``), where known; segments then start within them (``_plan``)."""
        self.rng = rng
        self.expert.reset()
        self.expert_steps = 0
        self.expert_done = False
        self.segment: dict | None = None
        self.starts = self._plan(rng, task_steps)

    def _plan(self, rng, task_steps: int | None = None) -> list[int]:
        """Expert steps at which the segments start: drawn from ``extraneous.start``, and
        with ``task_steps`` no later than its last step, so that each segment is followed by
        at least one expert step (a demo shorter than ``start``'s low end draws its last)."""
        cfg = self.extraneous
        if cfg is None or cfg.count == 0:
            return []
        hi = min(cfg.start[1], self.episode_steps - 1)
        if task_steps is not None and cfg.start_within_task:
            hi = min(hi, max(task_steps - 1, 0))
        lo = min(cfg.start[0], hi)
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
        due = self.starts and (self.starts[0] == self.expert_steps or self.expert_done)
        if self.segment is None and due:
            self.starts.pop(0)
            cfg = self.extraneous
            away, back = cfg.legs(self.space.kind)
            reach = away * self.expert.max_step
            point = excursion_point(self.task, ee, self.rng, reach, self.low, self.high)
            self.segment = {
                "home": ee.copy(),
                "point": point,
                "away": away,
                "back": back,
            }
        if self.segment is not None:
            action = self._segment_step(ee)
            if action is not None:
                return action, {"extraneous": True}
        if self.expert_done or self.expert_steps >= self.episode_steps:
            return None, {}
        self.expert_steps += 1
        d = self.expert.displacement(ee, state)
        if self.expert.done:
            # the task is done: the demo ends at once, as a teleoperator stops recording
            # (and panda-gym an episode on success); a segment still planned happens first
            # (the demonstrator fumbles before stopping). Frames of holding still would
            # teach a clone to stop short of the goal: a Push Oracle from demos that held
            # still for 3 frames succeeds in 54.7 %, from demos that end at once in 64.7 %;
            # and the six discrete moves have no "stay".
            self.expert_done = True
            return self(obs)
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

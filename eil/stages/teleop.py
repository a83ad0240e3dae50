"""Teleoperated collection (paper 4.2): the person at the keyboard (``eil/hw/teleop.py``)
drives the Franka or the sim with the six discrete moves; episodes are written in the same
dataset format as scripted sim collection."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from eil import EilError
from eil.config import load_task_config
from eil.data.dataset import DatasetWriter
from eil.data.episode import episode_data
from eil.hw.teleop import Discard, TeleopPolicy, keyboard_keys, replay_keys
from eil.robots.actions import ActionSpace
from eil.robots.base import Robot
from eil.robots.loop import run_episode
from eil.robots.registry import make_robot
from eil.robots.trace import TaskTrace
from eil.seeding import episode_seeds
from eil.stages.cameras import make_camera

__all__ = [
    "ScriptedOperator",
    "TeleopPolicy",
    "collect_teleop",
    "keyboard_keys",
    "replay_keys",
    "teleop_robot",
]


def teleop_robot(robot: str, task: str, image_size: int, host: str, camera: str) -> Robot:
    """The (unconnected) discrete robot a person drives: the sim, or the Franka filmed by
    ``camera`` (realsense, or the sim mirror of ``task``)."""
    space = ActionSpace("discrete", load_task_config(task).step_m["discrete"])
    if robot == "sim":
        return make_robot("sim", task=task, action_space=space, image_size=image_size)
    if robot == "franka":
        cam = make_camera(camera, task, image_size)
        return make_robot(
            "franka", host=host, camera=cam, action_space=space, image_size=image_size
        )
    raise EilError(f"unknown robot {robot!r} (sim or franka)")


def collect_teleop(
    robot: Robot,
    operator: TeleopPolicy | ScriptedOperator,
    out: Path,
    task: str,
    *,
    max_episodes: int = 100,
    max_steps: int = 500,
    force: bool = False,
    on_episode: Callable[[int], None] | None = None,
) -> int:
    """Record the episodes ``operator`` drives (a person's keys through a ``TeleopPolicy``,
    or a ``ScriptedOperator``) into ``out`` (atomically); returns how many were kept."""
    if robot.action_space.kind != "discrete":
        raise EilError("teleoperation uses the six discrete moves: the robot must be discrete")
    attrs = {
        "task": task,
        "robot": robot.name,
        "action_space": "discrete",
        "step_m": robot.action_space.step_m,
        "image_size": robot.image_size,
        "perfect": operator.perfect,
        "teleop": True,
    }
    if robot.task is not None and robot.task.config is not None:
        # the scene a sim or sim camera films, as scripted collection records it (what
        # eil train --mirror reads); a real camera's scene records none
        attrs["config"] = {"task": robot.task.config.model_dump(mode="json")}
    trace = TaskTrace(robot.task)
    kept = 0
    with DatasetWriter(Path(out), attrs, force=force) as writer, robot:
        for index in range(max_episodes * 10):  # discarded attempts do not count
            if kept >= max_episodes or operator.quit:
                break
            obs = robot.reset(seed=index)
            operator.reset()
            trace.start()  # the sim's or the sim camera's scene; nothing for a real one
            try:
                log = run_episode(robot, operator, obs, max_steps, on_step=trace.record)
            except Discard:
                continue
            if len(log) == 0:
                continue
            attrs = {"episode": kept, "seed": index, **robot.episode_attrs}
            writer.add(episode_data(log, "discrete", trace.metrics(log), attrs, trace.object_pos))
            kept += 1
            if on_episode is not None:
                on_episode(kept)
        if kept == 0:
            raise EilError("no episode was kept; nothing written")
    return kept


class ScriptedOperator:
    """A person who drives as the scripted discrete expert does, marking its extraneous
    segments as the ``e`` key would: the paper's real-robot collection played by a script,
    an operator for ``collect_teleop`` in place of a ``TeleopPolicy``. Closed loop on the
    robot it drives (its measured gripper, its task's scene), as a person watching the arm
    is: the sim lags a discrete move's target (about 1.2 of 2 cm a move), franky-sim reaches
    it, so keys planned on one would miss the goal on the other. Episode ``i``'s segments
    are drawn from (``seed``, ``i``); ``episodes`` of them, then it quits."""

    def __init__(self, robot: Robot, episodes: int, seed: int = 0, perfect: bool = False):
        from eil.sim.experts import Demonstrator  # pybullet's banner, only when scripted

        if robot.task is None:
            raise EilError(f"--teleop script needs a task scene: {robot.name} has none")
        task = robot.task.config
        self.demonstrator = Demonstrator(robot, None if perfect else task.extraneous)
        self.episodes, self.seed, self.perfect = episodes, seed, perfect
        self.started, self.quit = 0, False

    def reset(self) -> None:
        self.demonstrator.reset(episode_seeds(self.seed, self.started)[1])
        self.started += 1

    def __call__(self, obs):
        action, info = self.demonstrator(obs)
        if action is None and self.started >= self.episodes:
            self.quit = True
        return action, info

"""The one control loop (observe -> policy -> act), shared by collection, evaluation and
deployment. It speaks only to the ``Robot`` interface.

A command the safety layer refuses (a joint would jump, IK finds no pose) is never sent.
Collection and deployment stop there (an expert never asks for one; on the arm a person
looks before it goes on); in the sim, an evaluation and the env the acting baselines learn
in (``eil/sim/env.py``) hold: the arm stays where it is and the episode goes on, the
refusal counted (``act_or_hold``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from eil.robots.base import Applied, Observation, Robot
from eil.robots.kinematics import IKError
from eil.robots.safety import UnsafeCommand

# A policy maps an observation to (action, info); action None ends the episode.
Policy = Callable[[Observation], tuple[object, dict]]


def act_or_hold(robot: Robot, action) -> tuple[Applied | None, str | None]:
    """``robot.act(action)`` and no refusal, or, where the safety layer refuses the command,
    nothing sent (the arm holds where it is) and why."""
    try:
        return robot.act(action), None
    except (UnsafeCommand, IKError) as refused:
        return None, str(refused)


@dataclass
class Step:
    obs: Observation
    action: object
    applied: Applied | None  # None: refused, nothing sent (``hold``)
    info: dict
    policy_s: float
    act_s: float


@dataclass
class EpisodeLog:
    steps: list[Step] = field(default_factory=list)
    final_obs: Observation | None = None

    def __len__(self) -> int:
        return len(self.steps)


def run_episode(
    robot: Robot,
    policy: Policy,
    first_obs: Observation,
    max_steps: int,
    on_step: Callable[[Step], None] | None = None,
    hold: bool = False,
) -> EpisodeLog:
    """Run ``policy`` from ``first_obs`` for at most ``max_steps`` actions.

    Records every observation with the action taken from it and what the robot applied, and
    the observation after the last action (``final_obs``) for metrics. A refused command
    raises, or with ``hold`` is recorded (``applied`` None, ``info["refused"]``) and the
    episode goes on.
    """
    log = EpisodeLog()
    obs = first_obs
    for _ in range(max_steps):
        t0 = time.perf_counter()
        action, info = policy(obs)
        t1 = time.perf_counter()
        if action is None:
            break
        if hold:
            applied, refused = act_or_hold(robot, action)
            info = info if refused is None else {**info, "refused": refused}
        else:
            applied = robot.act(action)
        t2 = time.perf_counter()
        step = Step(obs, action, applied, info, t1 - t0, t2 - t1)
        log.steps.append(step)
        if on_step is not None:
            on_step(step)
        obs = robot.observe()
    log.final_obs = obs
    return log

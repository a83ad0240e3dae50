"""The one control loop (observe -> policy -> act), shared by collection, evaluation and
deployment. It speaks only to the ``Robot`` interface."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from eil.robots.base import Applied, Observation, Robot

# A policy maps an observation to (action, info); action None ends the episode.
Policy = Callable[[Observation], tuple[object, dict]]


@dataclass
class Step:
    obs: Observation
    action: object
    applied: Applied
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
) -> EpisodeLog:
    """Run ``policy`` from ``first_obs`` for at most ``max_steps`` actions.

    Records every observation with the action taken from it and what the robot applied, and
    the observation after the last action (``final_obs``) for metrics.
    """
    log = EpisodeLog()
    obs = first_obs
    for _ in range(max_steps):
        t0 = time.perf_counter()
        action, info = policy(obs)
        t1 = time.perf_counter()
        if action is None:
            break
        applied = robot.act(action)
        t2 = time.perf_counter()
        step = Step(obs, action, applied, info, t1 - t0, t2 - t1)
        log.steps.append(step)
        if on_step is not None:
            on_step(step)
        obs = robot.observe()
    log.final_obs = obs
    return log

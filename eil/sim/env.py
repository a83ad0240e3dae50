"""A Gymnasium environment over a sim task, for the baselines that learn by acting (RL with
the embedding reward, RIL-Co): the seam through which Stable-Baselines3 drives the sim.

Observations are the low-level state (``eil.robots.task.low_level_state``: gripper, goal,
object), actions those of the robot's action space (a Box in [-1, 1]^3, or the six discrete
moves). The reward is ``reward(observation, action, state)`` of the frame the action was
taken from (the image there for an embedding reward, the state for a state-based one), by
default the negative of the task's distance of that frame (``SimTask.distances``: the
gripper's to the goal for Reach, the cube's to the goal on the table for Push, the
gripper's to the orbit for Stir), in metres. An episode is truncated after ``max_steps``
actions; it never terminates early (as the evaluation runs each episode for its whole
length).

A step the safety layer refuses (a joint would jump, IK finds no pose: exploration reaches
such corners of the workspace) sends nothing and the episode goes on, as in an evaluation
(``eil.robots.loop.act_or_hold``): the step counts and earns its reward, ``info["refused"]``
says why and ``refused`` counts them (ending the episode would spare the agent the rest of
its negative rewards, and so teach it to be refused).

``info["task_distance"]`` is that distance of the frame the action was taken from, whatever
the reward: privileged, for scoring a learned reward, never an observation.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

from eil.config import load_task_config
from eil.robots import Observation, make_robot
from eil.robots.actions import ActionSpace
from eil.robots.loop import act_or_hold
from eil.robots.task import STATE_DIM, low_level_state
from eil.seeding import episode_seeds

# (the observation an action was taken from, the action, the low-level state then) -> reward
Reward = Callable[[Observation, np.ndarray, np.ndarray], float]


class SimEnv(gym.Env):
    """One sim task as a Gymnasium env (the module docstring says what it sees and earns).
    ``seed`` of ``reset`` picks the scene (as a collection seed does); without one, scenes
    follow from the env's own ``scene_seed`` and a count."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        task: str = "reach",
        action_space: str = "continuous",
        image_size: int = 84,
        max_steps: int | None = None,
        reward: Reward | None = None,
        scene_seed: int = 0,
    ):
        space = ActionSpace(action_space, load_task_config(task).step_m[action_space])
        self.robot = make_robot("sim", task=task, image_size=image_size, action_space=space)
        self.robot.connect()
        self.task = self.robot.task
        self.max_steps = max_steps or self.robot.task_config.episode_steps
        self.reward_fn = reward or self._distance_reward
        self.scene_seed, self.episodes = scene_seed, 0
        # positions in the base frame: the arm reaches under a metre, so 2 m bounds them all
        self.observation_space = gym.spaces.Box(-2.0, 2.0, (STATE_DIM,), np.float32)
        if self.robot.action_space.kind == "continuous":
            self.action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        else:
            self.action_space = gym.spaces.Discrete(6)
        self.obs: Observation | None = None
        self.steps = 0
        self.refused = 0  # steps the safety layer refused, over the env's life

    def _state(self) -> np.ndarray:
        return low_level_state(self.obs.ee_pos, self.task.state())

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed, _ = episode_seeds(self.scene_seed, self.episodes)
        self.episodes += 1
        self.obs = self.robot.reset(seed=int(seed))
        self.steps = 0
        return self._state(), {}

    def step(self, action):
        action = np.asarray(action, np.float32) if self.action_space.shape else int(action)
        reward = float(self.reward_fn(self.obs, action, self._state()))
        # the task's own distance of the same frame, to score a learned reward by (never
        # seen by the agent)
        info = {"task_distance": self._distance(self.obs)}
        _, refused = act_or_hold(self.robot, action)
        if refused is not None:
            info["refused"] = refused
        self.refused += refused is not None
        self.obs = self.robot.observe()
        self.steps += 1
        return self._state(), reward, False, self.steps >= self.max_steps, info

    def _distance(self, obs: Observation) -> float:
        where = self.task.state().object_pos
        where = None if where is None else np.asarray(where, np.float64)[None]
        return float(self.task.distances(np.asarray(obs.ee_pos, np.float64)[None], where)[0])

    def _distance_reward(self, obs: Observation, action, state) -> float:
        return -self._distance(obs)

    def close(self) -> None:
        self.robot.close()

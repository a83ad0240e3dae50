"""The paper's RL baseline: reinforcement learning in the sim with the embedding reward.

The goal embedding is the mean of the demos' last-frame embeddings, and the reward of a step
the negative L2 distance of the embedding of the frame the action was taken from, with that
action, to it (paper section 4.2, "Reinforcement learning with embedding-based reward").
The embeddings are the frame encoder's (the paper's state-action embedding; a run's
temporal head, which needs a demo's past, is not used). Stable-Baselines3 learns: SAC for
continuous actions, PPO for the six moves (SAC has no discrete form). The agent sees the
low-level state (``eil.sim.env``: gripper, goal, object), as the paper's RIL-Co does; the
paper does not say what its RL agent sees, and an image-based agent does not learn in this
CPU budget. Training scenes come from ``scene_seed``, which no collection or evaluation
seed produces.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from pydantic import ConfigDict, Field
from scipy.stats import spearmanr
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

from eil import interrupts
from eil.choices import ActionKind, TaskName
from eil.config import Strict, load_task_config
from eil.embed.encode import FrameEncoder, encode
from eil.policy.agent import STATE_POLICY
from eil.robots import Observation
from eil.runs import RunDir
from eil.sim.env import SimEnv

TITLE = "RL: embedding reward"  # of its returns figure


class RLConfig(Strict):
    """What ``train_rl`` trains: the task, the encoder and demos of the reward, the budget."""

    model_config = ConfigDict(frozen=True)

    task: TaskName = "reach"
    action_space: ActionKind = "continuous"
    image_size: int = Field(84, ge=16)
    encoder: Path  # the embed run whose frame encoder gives the reward
    data: Path  # the demos whose last frames give the goal embedding
    steps: int = Field(20_000, ge=2)  # environment steps (reward_check ranks 2 or more)
    seed: int = 0
    scene_seed: int = Field(500_000, ge=0)  # training scenes (episode i from (seed, i))
    length_factor: float = Field(1.2, gt=0)  # episode length x the task's, as eil eval's


def goal_embedding(embeddings: list[np.ndarray]) -> np.ndarray:
    """The mean of each demo's last-frame embedding."""
    return np.mean([e[-1] for e in embeddings], axis=0).astype(np.float32)


def embedding_reward(embedding: np.ndarray, goal: np.ndarray) -> float:
    """The negative L2 distance of ``embedding`` to ``goal``."""
    return -float(np.linalg.norm(np.asarray(embedding, np.float64) - goal))


class EmbeddingReward:
    """``SimEnv``'s reward: each step's frame and action embedded, their distance to the
    goal embedding negated."""

    def __init__(self, encoder: FrameEncoder, goal: np.ndarray):
        self.encoder, self.goal = encoder, goal

    def __call__(self, obs: Observation, action, state=None) -> float:
        return embedding_reward(self.encoder(obs.rgb, action, obs.ee_pos, obs.ee_vel), self.goal)


def _rank_correlation(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman's; None where either is constant (it orders nothing: Spearman's is
    undefined, and 0 would read as "uncorrelated")."""
    return None if np.ptp(a) == 0 or np.ptp(b) == 0 else float(spearmanr(a, b).statistic)


def reward_check(
    rewards: np.ndarray,
    distances: np.ndarray,
    success_m: float,
    action_lengths: np.ndarray | None = None,
) -> dict:
    """How well a learned reward leads to the task, over the frames the agent visited
    (``distances``: the env's privileged ``task_distance`` of each, the task's own distance
    of the frame, which only scores):

    - ``rank_correlation``: Spearman's, of the reward with the negated distance (1: the
      reward orders the frames as the task's nearness does; 0: not at all);
    - ``distance_at_best_reward_m``: the mean distance of the 1 % of frames with the highest
      rewards (at least one frame): where maximising the reward leads; None for a constant
      reward, which leads nowhere;
    - ``closest_m`` and ``success_share``: the nearest frame visited, and the share of frames
      under the task's success distance ``success_m``;
    - ``action_rank_correlation`` (continuous actions: ``action_lengths``): Spearman's, of
      the reward with the negated length of the action taken. The reward embeds the action
      too, and the demos end holding still: near 1, a short action earns the reward
      wherever the gripper is."""
    rewards, distances = np.asarray(rewards, float), np.asarray(distances, float)
    lengths = None if action_lengths is None else np.asarray(action_lengths, float)
    sizes = {len(distances)} | ({len(lengths)} if lengths is not None else set())
    if sizes != {len(rewards)} or len(rewards) < 2:
        raise ValueError(
            f"reward_check: {len(rewards)} rewards, {len(distances)} distances"
            + ("" if lengths is None else f", {len(lengths)} action lengths")
            + ": needs one distance (and action length) a reward, and at least 2 frames"
        )
    best = np.argsort(-rewards, kind="stable")[: max(1, len(rewards) // 100)]
    check = {
        "frames": len(rewards),
        "rank_correlation": _rank_correlation(rewards, -distances),
        "distance_at_best_reward_m": float(distances[best].mean()) if np.ptp(rewards) else None,
        "closest_m": float(distances.min()),
        "success_share": float(np.mean(distances < success_m)),
    }
    if lengths is not None:
        check["action_rank_correlation"] = _rank_correlation(rewards, -lengths)
    return check


def plot_reward_check(rewards, distances, success_m: float, out: Path, title: str) -> None:
    """The learned reward of each visited frame against the task's distance of it."""
    fig = Figure(figsize=(5, 3.2))
    ax = fig.subplots()
    ax.scatter(100 * np.asarray(distances), rewards, s=2, alpha=0.25, lw=0)
    ax.axvline(100 * success_m, color="k", lw=0.8, ls="--", label="success distance")
    ax.legend(fontsize=8)
    ax.set(xlabel="task distance (cm)", ylabel="reward", title=title)
    fig.tight_layout()
    fig.savefig(out, dpi=100)


class _Progress(BaseCallback):
    """Environment steps to ``progress``; a Ctrl-C that Python swallowed stops here. Keeps
    each step's reward and the env's ``task_distance`` of it, and the length of each
    continuous action (``lengths``), for ``reward_check``."""

    def __init__(self, progress: Callable[[int], None] | None, lengths: bool):
        super().__init__()
        self.progress, self.lengths = progress, lengths
        self.rewards: list[float] = []
        self.distances: list[float] = []
        self.action_lengths: list[float] = []

    def _on_step(self) -> bool:
        interrupts.raise_if_interrupted()
        steps = zip(
            self.locals["rewards"], self.locals["infos"], self.locals["actions"], strict=True
        )
        for reward, info, action in steps:
            self.rewards.append(float(reward))
            self.distances.append(float(info["task_distance"]))
            if self.lengths:
                self.action_lengths.append(float(np.linalg.norm(action)))
        if self.progress is not None:
            self.progress(self.num_timesteps)
        return True


def train_rl(
    cfg: RLConfig, out: Path, force: bool = False, progress: Callable[[int], None] | None = None
) -> dict:
    """Train the RL baseline into the run folder ``out``: model.zip, state_policy.json (what
    ``eil eval`` runs it by), metrics.json (the episode returns, ``reward_check`` of the
    frames it visited), returns.png and reward.png."""
    task_cfg = load_task_config(cfg.task)
    max_steps = task_cfg.episode_length(cfg.length_factor)
    with RunDir(out, force=force, inputs=(cfg.encoder, cfg.data)) as run:
        goal = goal_embedding(encode(cfg.encoder, cfg.data))
        reward = EmbeddingReward(FrameEncoder(cfg.encoder, cfg.data), goal)
        env = Monitor(
            SimEnv(cfg.task, cfg.action_space, cfg.image_size, max_steps, reward, cfg.scene_seed)
        )
        algo = SAC if cfg.action_space == "continuous" else PPO
        model = algo("MlpPolicy", env, seed=cfg.seed, device="cpu", verbose=0)
        continuous = cfg.action_space == "continuous"
        seen = _Progress(progress, lengths=continuous)
        t0 = time.perf_counter()
        try:
            model.learn(total_timesteps=cfg.steps, callback=seen)
        finally:
            env.close()
        seconds = time.perf_counter() - t0
        info = {
            "algo": algo.__name__.lower(),
            "reward": "embedding",
            "encoder": str(cfg.encoder),
            "goal_demos": str(cfg.data),
        }
        # Stir: the share of frames this near the orbit (its success judges their mean)
        success_m = task_cfg.success_threshold_m
        lengths = seen.action_lengths if continuous else None
        check = reward_check(seen.rewards, seen.distances, success_m, lengths)
        plot_reward_check(seen.rewards, seen.distances, success_m, run.file("reward.png"), TITLE)
        metrics = {"seconds": seconds, "reward_check": check}
        return finish_state_policy(run, cfg, model, env, info, metrics, TITLE)


def finish_state_policy(run: RunDir, cfg, model, env, info: dict, metrics: dict, title: str):
    """A trained state policy's folder, complete: model.zip, state_policy.json (what eil
    eval runs it by: ``info`` and the task's action space, step and image size),
    config.json, metrics.json (``metrics`` and the episode returns), returns.png."""
    task_cfg = load_task_config(cfg.task)
    model.save(run.file("model.zip"))
    returns = [float(r) for r in env.get_episode_rewards()]
    info = {
        "task": cfg.task,
        "action_space": cfg.action_space,
        "step_m": task_cfg.step_m[cfg.action_space],
        "image_size": cfg.image_size,
        **info,
    }
    length = task_cfg.episode_length(cfg.length_factor)
    metrics = {"env_steps": cfg.steps, **metrics, "episode_steps": length}
    metrics["episode_returns"] = returns
    metrics["refused_steps"] = env.unwrapped.refused  # by the safety layer (eil/sim/env.py)
    run.write_json("config.json", cfg.model_dump())
    run.write_json("metrics.json", metrics)
    run.write_json(STATE_POLICY, info)
    plot_returns({"": returns}, length, run.file("returns.png"), title)
    run.mark_complete()
    return metrics


def return_ends(returns: list[float]) -> tuple[float, float]:
    """Where a policy's episode returns started and ended over its training: the mean of
    the first and of the last tenth of its episodes."""
    tenth = max(1, len(returns) // 10)
    return float(np.mean(returns[:tenth])), float(np.mean(returns[-tenth:]))


def plot_returns(curves: dict[str, list[float]], length: int, out: Path, title: str) -> None:
    """Each episode's return against the environment steps taken by its end, one line per
    curve (a legend of their names when there are several: a method's training seeds)."""
    fig = Figure(figsize=(5, 3.2))
    ax = fig.subplots()
    for name, returns in curves.items():
        ax.plot(np.arange(1, len(returns) + 1) * length, returns, lw=0.8, label=name)
    if len(curves) > 1:
        ax.legend(fontsize=8)
    ax.set(xlabel="environment step", ylabel="episode return", title=title)
    fig.tight_layout()
    fig.savefig(out, dpi=100)

"""The paper's RIL-Co baseline: Robust Imitation Learning with Co-pseudo-labeling
(Tangkaratt, Charoenphakdee and Sugiyama, AISTATS 2021), on low-level states and actions
with access to the sim, as the EIL paper gives it (section 4.2).

Adversarial imitation with a symmetric loss, made robust to the non-expert part of the
demos by co-pseudo-labeling: the demos' (state, action) pairs are split into two halves,
each with its own discriminator. A discriminator learns its half as expert (+1) and the
agent's pairs as not (-1), and besides them the pairs of the *other* half that the *other*
discriminator scores lowest (below 0, at most a batch of them) as not expert either, weighed
``prior`` against the agent's. The loss is the sigmoid loss, l(z) = sigmoid(-z), symmetric
(l(z) + l(-z) = 1), which the method's robustness rests on; a gradient penalty keeps the
discriminators smooth. The agent, Stable-Baselines3's PPO (on-policy: each rollout is
rewarded by the discriminator of its time, then the discriminators learn from it), is
rewarded -l(g_1(s, a)). As the released code (after pytorch-a2c-ppo-acktr-gail) trains them,
the discriminators see the pairs standardised (here by the demos' mean and spread: raw
positions span centimetres, under which the penalty's unit gradient cannot separate
anything) and make several passes over each rollout, many over the first few.

What we wrote ourselves: the discriminators and their update (a few lines of torch, after
the paper); SB3 runs the policy and the environment (``eil.sim.env``). The ``imitation``
library's adversarial trainers would fit, but its releases pin gymnasium 0.29 and SB3 2.2.
The demos' states are rebuilt from what the dataset records (gripper position, the goal, the
Push cube's privileged trace); a policy sees that low-level state, never images.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from pydantic import ConfigDict, Field
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from torch import nn

from eil import EilError, interrupts
from eil.choices import ActionKind, TaskName
from eil.config import Strict, load_task_config
from eil.data.dataset import Dataset
from eil.robots.task import TaskState, low_level_state
from eil.runs import RunDir
from eil.sim.env import SimEnv
from eil.stages.rl import finish_state_policy

TITLE = "RIL-Co: discriminator reward"  # of its returns figure


class RILCoConfig(Strict):
    """What ``train_rilco`` trains: the task, the demos, the budget and the method's knobs."""

    model_config = ConfigDict(frozen=True)

    task: TaskName = "reach"
    action_space: ActionKind = "continuous"
    image_size: int = Field(84, ge=16)
    data: Path  # the demos (with their extraneous segments)
    steps: int = Field(20_000, ge=1)  # environment steps
    seed: int = 0
    scene_seed: int = Field(600_000, ge=0)  # training scenes (none a collection or eval seed)
    length_factor: float = Field(1.2, gt=0)  # episode length x the task's, as eil eval's
    prior: float = Field(0.5, ge=0, le=1)  # weight of the pseudo-labelled pairs (lambda)
    batch: int = Field(128, ge=2)  # discriminator batch (and pseudo-label budget)
    pool: int = Field(5, ge=1)  # x batch: the other half's pairs a pseudo-label is chosen from
    # the released code's 10 holds the discriminators near chance on standardised Reach-like
    # pairs (reward 0.10 apart for demos and a random agent, against 0.32 with 1: tests)
    grad_penalty: float = Field(1.0, ge=0)
    lr: float = Field(1e-3, gt=0)  # the released code's
    rollout: int = Field(1024, ge=8)  # PPO's steps per update
    epochs: int = Field(5, ge=1)  # discriminator passes over each rollout
    warmup_rollouts: int = Field(10, ge=0)  # the first rollouts, which get warmup_epochs
    warmup_epochs: int = Field(100, ge=1)


def sigmoid_loss(z: torch.Tensor) -> torch.Tensor:
    """The symmetric sigmoid loss, mean over the batch."""
    return torch.sigmoid(-z).mean()


def encode_actions(actions: np.ndarray, kind: str) -> np.ndarray:
    """(N, 3) continuous actions as they are, discrete moves one-hot (N, 6)."""
    if kind == "continuous":
        return np.asarray(actions, np.float32).reshape(len(actions), 3)
    return np.eye(6, dtype=np.float32)[np.asarray(actions, np.int64).reshape(-1)]


def demo_pairs(data: Path, kind: str) -> np.ndarray:
    """Every (low-level state, action) pair of the demos in ``data``, one row each."""
    rows = []
    with Dataset(data) as ds:
        for ep in ds:
            goal = np.asarray(ep.attrs["goal"], np.float64)
            ee, cube = ep.obs("ee_pos"), ep.privileged("object_pos")
            states = [
                low_level_state(ee[t], TaskState(goal, None if cube is None else cube[t]))
                for t in range(len(ep))
            ]
            rows.append(np.concatenate([np.stack(states), encode_actions(ep.actions, kind)], 1))
    return np.concatenate(rows).astype(np.float32)


def discriminator(width: int) -> nn.Module:
    """An MLP scoring a (state, action) pair: positive for expert-like (RIL-Co's sizes)."""
    return nn.Sequential(nn.Linear(width, 100), nn.Tanh(), nn.Linear(100, 100), nn.Tanh(),
                         nn.Linear(100, 1))  # fmt: skip


class CoDiscriminators:
    """The two discriminators over the two halves of the demos (the module docstring)."""

    def __init__(self, pairs: np.ndarray, cfg: RILCoConfig, rng: np.random.Generator):
        if len(pairs) < 4:
            raise EilError(f"RIL-Co needs demos to learn from: {len(pairs)} (state, action) pairs")
        # the demos' spread, floored where a column barely varies (the zeros of a task
        # without an object, or the goal's height)
        self.mean = torch.from_numpy(pairs.mean(0))
        self.scale = torch.from_numpy(np.maximum(pairs.std(0), 1e-2))
        pairs = self._standard(torch.from_numpy(pairs)).numpy()
        order = rng.permutation(len(pairs))
        half = len(pairs) // 2
        self.halves = [torch.from_numpy(pairs[order[:half]]), torch.from_numpy(pairs[order[half:]])]
        self.nets = [discriminator(pairs.shape[1]) for _ in range(2)]
        self.opts = [torch.optim.Adam(n.parameters(), lr=cfg.lr) for n in self.nets]
        self.cfg, self.rng = cfg, rng

    def _standard(self, pairs: torch.Tensor) -> torch.Tensor:
        return (pairs - self.mean) / self.scale

    def _sample(self, pool: torch.Tensor, n: int) -> torch.Tensor:
        return pool[torch.from_numpy(self.rng.integers(len(pool), size=n))]

    def loss(self, i: int, agent: torch.Tensor) -> torch.Tensor:
        """Discriminator ``i``'s loss on a batch of the agent's pairs."""
        cfg, net, other = self.cfg, self.nets[i], self.nets[1 - i]
        expert = self._sample(self.halves[i], len(agent))
        loss_expert = sigmoid_loss(net(expert))
        loss_agent = sigmoid_loss(-net(agent))
        low = pseudo_negatives(
            other, self._sample(self.halves[1 - i], cfg.pool * cfg.batch), cfg.batch
        )
        if len(low) > 1:
            loss_agent = (1 - cfg.prior) * loss_agent + cfg.prior * sigmoid_loss(-net(low))
        return loss_expert + loss_agent + cfg.grad_penalty * _grad_penalty(net, expert, agent)

    def update(self, agent_pairs: np.ndarray, epochs: int = 1) -> float:
        """``epochs`` passes over the agent's pairs of a rollout, in shuffled batches; the
        mean loss."""
        agent_pairs = self._standard(torch.from_numpy(agent_pairs))
        losses = []
        for _ in range(epochs):
            order = torch.from_numpy(self.rng.permutation(len(agent_pairs)))
            for start in range(0, len(agent_pairs) - 1, self.cfg.batch):
                batch = agent_pairs[order[start : start + self.cfg.batch]]
                for i in range(2):
                    loss = self.loss(i, batch)
                    self.opts[i].zero_grad()
                    loss.backward()
                    self.opts[i].step()
                    losses.append(float(loss.detach()))
        return float(np.mean(losses)) if losses else 0.0

    @torch.no_grad()
    def reward(self, pair: np.ndarray) -> float:
        """-l(g_1(s, a)) of one (state, action) pair."""
        pair = self._standard(torch.from_numpy(pair[None]))
        return -float(sigmoid_loss(self.nets[0](pair)))


@torch.no_grad()
def pseudo_negatives(other: nn.Module, pool: torch.Tensor, batch: int) -> torch.Tensor:
    """The pairs of ``pool`` that ``other`` scores lowest, below 0 (not expert), at most
    ``batch`` of them: what a discriminator learns as not expert besides the agent's."""
    score = other(pool).squeeze(1)
    low = torch.argsort(score)[:batch]
    return pool[low[score[low] < 0]]


def _grad_penalty(net: nn.Module, expert: torch.Tensor, agent: torch.Tensor) -> torch.Tensor:
    """(|grad| - 1)^2 at points between expert and agent pairs."""
    mix = torch.rand(len(agent), 1)
    x = (mix * expert + (1 - mix) * agent).requires_grad_(True)
    (grad,) = torch.autograd.grad(net(x).sum(), x, create_graph=True)
    return ((grad.norm(dim=1) - 1) ** 2).mean()


class _Adversarial(BaseCallback):
    """After each PPO rollout the discriminators learn from it; progress and Ctrl-C."""

    def __init__(self, co: CoDiscriminators, kind: str, progress, losses: list):
        super().__init__()
        self.co, self.kind, self.progress, self.losses = co, kind, progress, losses
        self.rollouts = 0

    def _on_step(self) -> bool:
        interrupts.raise_if_interrupted()
        if self.progress is not None:
            self.progress(self.num_timesteps)
        return True

    def _on_rollout_end(self) -> None:
        buf = self.model.rollout_buffer
        states = buf.observations.reshape(-1, buf.observations.shape[-1])
        actions = buf.actions.reshape(len(states), -1)
        if self.kind == "continuous":  # SB3 keeps the sampled actions; the env took them clipped
            actions = np.clip(actions, -1.0, 1.0)
        actions = encode_actions(actions, self.kind)
        cfg = self.co.cfg
        epochs = cfg.warmup_epochs if self.rollouts < cfg.warmup_rollouts else cfg.epochs
        pairs = np.concatenate([states, actions], 1).astype(np.float32)
        self.losses.append(self.co.update(pairs, epochs))
        self.rollouts += 1


def train_rilco(
    cfg: RILCoConfig, out: Path, force: bool = False, progress: Callable[[int], None] | None = None
) -> dict:
    """Train RIL-Co into the run folder ``out`` (model.zip, state_policy.json, metrics.json
    with the episode returns and discriminator losses, returns.png)."""
    task_cfg = load_task_config(cfg.task)
    max_steps = task_cfg.episode_length(cfg.length_factor)
    torch.manual_seed(cfg.seed)
    with RunDir(out, force=force, inputs=(cfg.data,)) as run:
        co = CoDiscriminators(
            demo_pairs(cfg.data, cfg.action_space), cfg, np.random.default_rng(cfg.seed)
        )

        def reward(obs, action, state) -> float:
            return co.reward(
                np.concatenate([state, encode_actions(np.asarray([action]), cfg.action_space)[0]])
            )

        env = Monitor(
            SimEnv(cfg.task, cfg.action_space, cfg.image_size, max_steps, reward, cfg.scene_seed)
        )
        batch = min(64, cfg.rollout)  # SB3's default minibatch, or the whole rollout
        model = PPO(
            "MlpPolicy", env, n_steps=cfg.rollout, batch_size=batch, seed=cfg.seed, device="cpu"
        )
        losses: list[float] = []
        t0 = time.perf_counter()
        try:
            model.learn(cfg.steps, callback=_Adversarial(co, cfg.action_space, progress, losses))
        finally:
            env.close()
        metrics = {"seconds": time.perf_counter() - t0, "discriminator_loss": losses}
        info = {"algo": "ppo", "method": "rilco", "demos": str(cfg.data)}
        return finish_state_policy(run, cfg, model, env, info, metrics, TITLE)

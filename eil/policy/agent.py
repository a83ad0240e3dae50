"""Policies as the control loop sees them: observation -> (action, info). A trained image
policy (from a checkpoint), a state-based one (RL, RIL-Co) or the random baseline; each is
checked against the robot before it connects (action space, image size), so a mismatch
never reaches an arm."""

from __future__ import annotations

import warnings
from collections import deque
from pathlib import Path
from typing import get_args

import numpy as np
import torch
from stable_baselines3 import PPO, SAC

from eil import EilError
from eil.choices import ChunkUse, Runtime
from eil.config import load_task_config
from eil.policy.runtime import OnnxPolicyRunner, onnx_available
from eil.policy.train import load_policy
from eil.robots.actions import ActionSpace
from eil.robots.base import Observation, Robot
from eil.robots.task import low_level_state
from eil.runs import read_json, require_complete

RUNTIMES = get_args(Runtime)  # the one list of each, eil.choices's
CHUNK_USES = get_args(ChunkUse)
# ACT's temporal ensembling weights: w_i = exp(-m i), i = 0 the oldest prediction of a step
ENSEMBLE_DECAY = 0.01


class ChunkEnsemble:
    """ACT's temporal ensembling of action chunks: a policy predicts, at every step, the
    actions of this step and the next chunk - 1; the action taken is the weighted mean of
    every prediction made for this step so far (continuous actions, or move probabilities).
    With chunk 1 it is the prediction itself. ``reset`` begins an episode."""

    def __init__(self, chunk: int, decay: float = ENSEMBLE_DECAY):
        self.chunk, self.decay = chunk, decay
        self.reset()

    def reset(self) -> None:
        self.t = 0
        self.pending: deque[tuple[int, np.ndarray]] = deque()  # (step made at, (chunk, n))

    def __call__(self, steps: np.ndarray) -> np.ndarray:
        """This step's ``(chunk, n)`` predictions -> this step's ``(n,)`` action."""
        self.pending.append((self.t, steps))
        while self.pending[0][0] + self.chunk <= self.t:
            self.pending.popleft()
        now = np.stack([pred[self.t - made] for made, pred in self.pending])  # oldest first
        weights = np.exp(-self.decay * np.arange(len(now)))
        self.t += 1
        return (weights[:, None] * now).sum(0) / weights.sum()


class PolicyAgent:
    """A trained policy. ``runtime``: ``onnx`` runs the network in ONNX Runtime (the fastest
    correct CPU variant ``benchmarks/policy.py`` found; checked against torch at load time),
    ``torch`` under ``torch.inference_mode`` in channels-last layout, ``auto`` picks onnx on
    CPU when it is installed and its export checks out, torch otherwise. A chunked policy
    (``PolicyConfig.chunk``) acts by ACT's temporal ensemble (``chunks="ensemble"``) or on
    each chunk's first action alone (``"first"``)."""

    def __init__(
        self,
        model,
        blob: dict,
        device: str = "cpu",
        runtime: str = "auto",
        chunks: str = "ensemble",
    ):
        if runtime not in RUNTIMES:
            raise EilError(f"--runtime must be one of {', '.join(RUNTIMES)}, got {runtime!r}")
        if chunks not in CHUNK_USES:
            raise EilError(f"--chunks must be one of {', '.join(CHUNK_USES)}, got {chunks!r}")
        self.model = model.to(device).eval().to(memory_format=torch.channels_last)
        self.blob = blob
        self.device = device
        self.config = model.config
        self.mean = blob["state_mean"].to(device)
        self.std = blob["state_std"].to(device)
        self.step_m = float(blob["step_m"])
        self.task = blob.get("task")
        self.camera = blob.get("camera")
        self.name = str(blob.get("path", "policy"))
        self.onnx = None
        if runtime == "onnx" or (runtime == "auto" and device == "cpu"):
            self.onnx = _onnx_runner(model, required=runtime == "onnx")
        self.runtime = "torch" if self.onnx is None else "onnx"
        # "first": each chunk's first action alone, which an ensemble of one chunk takes
        self.ensemble = ChunkEnsemble(self.config.chunk if chunks == "ensemble" else 1)

    @classmethod
    def load(
        cls, path: Path, device: str = "cpu", runtime: str = "auto", chunks: str = "ensemble"
    ) -> PolicyAgent:
        model, blob = load_policy(path, device)
        return cls(model, blob, device, runtime, chunks)

    @property
    def action_space(self) -> ActionSpace:
        return ActionSpace(self.config.action_space, self.step_m)

    @property
    def image_size(self) -> int:
        return self.config.image_size

    @property
    def training(self) -> dict:
        """What the policy was trained with and on, as its checkpoint records it."""
        keys = ("train_config", "data", "selection", "train_frames")
        return {k: self.blob.get(k) for k in keys}

    def check(self, robot: Robot) -> None:
        check_fits(self, robot)

    def reset(self) -> None:
        """An episode begins: the chunks predicted in the last one are forgotten."""
        self.ensemble.reset()

    @torch.inference_mode()
    def __call__(self, obs: Observation):
        rgb = torch.from_numpy(np.ascontiguousarray(obs.rgb))[None].to(self.device)
        state = torch.from_numpy(np.concatenate([obs.ee_pos, obs.ee_vel]).astype(np.float32))
        state = (state[None].to(self.device) - self.mean) / self.std
        if self.onnx is not None:
            out = self.onnx(rgb.numpy(), state.numpy())
        else:
            out = self.model(rgb, state)[0].cpu().numpy()
        steps = out.reshape(self.config.chunk, self.config.n_outputs)
        if self.config.action_space == "discrete":
            logits = steps - steps.max(-1, keepdims=True)
            probs = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)
            return np.int64(self.ensemble(probs).argmax()), {}
        return np.clip(self.ensemble(steps), -1.0, 1.0).astype(np.float32), {}


def _onnx_runner(model, required: bool):
    """The ONNX Runtime twin of ``model``, or None (torch) when ``auto`` cannot have one."""
    if not onnx_available():
        if required:
            raise EilError("--runtime onnx needs onnx and onnxruntime (pip install -e .)")
        return None
    try:
        return OnnxPolicyRunner(model)
    except Exception as err:  # export unsupported, or it did not reproduce torch
        if required:
            raise EilError(f"--runtime onnx: {err}") from None
        warnings.warn(f"ONNX Runtime not used ({err}); running the policy in torch", stacklevel=2)
        return None


class RandomAgent:
    """Uniformly random actions (the paper's random baseline), seeded."""

    name = "random"
    task = None
    camera = None
    runtime = None
    training = None

    def __init__(self, action_space: ActionSpace, image_size: int, seed: int = 0):
        self.action_space, self.image_size = action_space, image_size
        self.rng = np.random.default_rng(seed)

    def check(self, robot: Robot) -> None:
        check_fits(self, robot)

    def reset(self) -> None:
        """Each action is drawn afresh: nothing to forget between episodes."""

    def __call__(self, obs: Observation):
        return self.action_space.sample(self.rng), {}


STATE_POLICY = "state_policy.json"  # marks a state policy's run folder


def is_state_policy(path: Path) -> bool:
    return (Path(path) / STATE_POLICY).is_file()


class StateAgent:
    """A state-based policy (RL with the embedding reward, RIL-Co) run as the image policies
    are: a Stable-Baselines3 model (``model.zip``) acting, deterministically, from the
    low-level state (``eil.robots.task.low_level_state``), which it reads from the task of
    the robot it is checked against; a robot without a task (the real arm) cannot run it."""

    camera = None
    runtime = "sb3"

    def __init__(self, path: Path):
        path = Path(path)
        self.info = read_json(path / STATE_POLICY)  # one line when missing or corrupt
        try:
            algo = {"sac": SAC, "ppo": PPO}[self.info["algo"]]
            self.task, self.image_size = self.info["task"], int(self.info["image_size"])
            kind, step_m = self.info["action_space"], float(self.info["step_m"])
        except (KeyError, TypeError, ValueError) as err:
            raise EilError(
                f"{path / STATE_POLICY}: not a state policy's record ({err!r})"
            ) from None
        self.model = algo.load(path / "model.zip", device="cpu")
        self.name = str(path)
        self.action_space = ActionSpace(kind, step_m)
        self.scene = None

    @property
    def training(self) -> dict:
        return self.info

    def check(self, robot: Robot) -> None:
        check_fits(self, robot)
        if robot.task is None:
            raise EilError(f"policy {self.name} acts from the task's state: {robot.name} has none")
        self.scene = robot.task

    def reset(self) -> None:
        """It acts from the state alone: nothing to forget between episodes."""

    def __call__(self, obs: Observation):
        if self.scene is None:
            raise EilError(f"policy {self.name}: check(robot) first (it reads the task's state)")
        state = low_level_state(obs.ee_pos, self.scene.state())
        action, _ = self.model.predict(state, deterministic=True)
        if self.action_space.kind == "discrete":
            return np.int64(action), {}
        return np.clip(action, -1.0, 1.0).astype(np.float32), {}


def check_fits(agent, robot: Robot) -> None:
    """Refuse a policy whose action space, step, image size or (sim) camera differs from the
    robot's."""
    mine, theirs = agent.action_space, robot.action_space
    if mine.kind != theirs.kind:
        raise EilError(
            f"policy {agent.name} outputs {mine.kind} actions but the {robot.name} robot takes "
            f"{theirs.kind} actions"
        )
    if not np.isclose(mine.step_m, theirs.step_m):
        raise EilError(
            f"policy {agent.name} was trained with {mine.step_m} m steps, the robot uses "
            f"{theirs.step_m} m"
        )
    if agent.image_size != robot.image_size:
        raise EilError(
            f"policy {agent.name} expects {agent.image_size} px images but the camera gives "
            f"{robot.image_size} px"
        )
    filmed = robot.camera_view
    if agent.camera is not None and filmed is not None and agent.camera != filmed:
        raise EilError(
            f"policy {agent.name} was trained on images from the camera {agent.camera}, "
            f"but the {robot.name} robot films with {filmed}"
        )


def make_agent(
    policy: str | Path,
    action_space: ActionSpace | None,
    image_size: int,
    seed: int = 0,
    runtime: str = "auto",
    allow_incomplete: bool = False,
    chunks: str = "ensemble",
):
    """``"random"`` (needs the action space) or a policy run folder / .pt file, whose
    training must have finished (``allow_incomplete``: a warning instead); ``chunks``: how
    a chunked policy acts (``PolicyAgent``)."""
    if str(policy) == "random":
        if action_space is None:
            raise EilError("--policy random needs the action space")
        return RandomAgent(action_space, image_size, seed)
    if is_state_policy(policy):
        require_complete(Path(policy), "policy", allow_incomplete)
        return StateAgent(Path(policy))
    agent = PolicyAgent.load(Path(policy), runtime=runtime, chunks=chunks)  # corrupt: fails first
    require_complete(Path(policy), "policy", allow_incomplete)
    return agent


def task_agent(
    policy: str | Path,
    task: str | None,
    action_space: str | None,
    image_size: int,
    **options,
) -> tuple[PolicyAgent | RandomAgent, str]:
    """The agent of ``policy`` and the task it will act in (``make_agent``'s ``options``).
    ``"random"`` moves in ``action_space`` with the step of ``task`` (default reach); a
    trained policy brings its own space and task, and one trained on another ``task`` is
    refused."""
    space = None
    if str(policy) == "random" and action_space is not None:
        space = ActionSpace(action_space, load_task_config(task or "reach").step_m[action_space])
    agent = make_agent(policy, space, image_size, **options)
    name = task or agent.task or "reach"
    if agent.task is not None and agent.task != name:
        raise EilError(f"policy {policy} was trained on {agent.task}, not {name}")
    return agent, name

"""The visuomotor policy (paper 3.2.4): an image backbone (ResNet-18 as the paper; a light
conv net for quick CPU runs), optionally the gripper state (position and velocity, never the
goal or the object), and a head: three continuous action components trained with L2, or
logits over the six discrete moves trained with cross-entropy; optionally for the next few
steps at once (an action chunk, as ACT predicts them), which the agent ensembles over time."""

from __future__ import annotations

from pathlib import Path

import torch
from pydantic import Field
from torch import nn

from eil.choices import ActionKind, Backbone
from eil.config import Strict
from eil.nets import image_backbone, prepare_images
from eil.robots.actions import DISCRETE_MOVES


class PolicyConfig(Strict):
    """Architecture of a policy network; stored in every policy checkpoint."""

    backbone: Backbone = "resnet18"
    action_space: ActionKind = "continuous"
    image_size: int = Field(84, ge=16, le=1024)
    use_state: bool = False
    # with use_state: also the velocity? Velocity lets a policy copy its previous action
    # (the "copycat" shortcut of behaviour cloning), so position alone is offered too.
    state_velocity: bool = True
    hidden_dim: int = Field(256, ge=8)
    state_dim: int = Field(64, ge=1)
    # actions predicted per frame: this step's and the next chunk - 1 (ACT's action chunks,
    # which commit to where a phase leads; the agent ensembles them over time). On Push's
    # Oracle they lowered success (docs/results.md), so the profiles keep 1
    chunk: int = Field(1, ge=1, le=64)

    @property
    def n_outputs(self) -> int:
        """Per predicted step: 3 action components or 6 move logits."""
        return 3 if self.action_space == "continuous" else len(DISCRETE_MOVES)


class PolicyNet(nn.Module):
    """(N, H, W, 3) uint8 images (+ (N, 6) normalised states) -> (N, chunk * 3) actions or
    (N, chunk * 6) move logits, step by step (with chunk 1: this step's). Continuous actions
    are learned standardised (the per-component mean and std of the training actions are
    buffers, saved with the weights): expert actions are small fractions of the step, and raw
    L2 on them learns slowly."""

    def __init__(self, config: PolicyConfig, backbone_weights: Path | None = None):
        super().__init__()
        self.config = config
        self.image = image_backbone(config.backbone, backbone_weights)
        width = self.image.out_dim
        if config.use_state:
            width_in = 6 if config.state_velocity else 3
            self.state = nn.Sequential(nn.Linear(width_in, config.state_dim), nn.ReLU())
            width += config.state_dim
        self.register_buffer("action_mean", torch.zeros(3))
        self.register_buffer("action_std", torch.ones(3))
        self.head = nn.Sequential(
            nn.Linear(width, config.hidden_dim),
            nn.ReLU(),
            nn.Linear(config.hidden_dim, config.chunk * config.n_outputs),
        )

    def forward(self, rgb: torch.Tensor, states: torch.Tensor | None = None) -> torch.Tensor:
        parts = [self.image(prepare_images(rgb))]
        if self.config.use_state:
            parts.append(self.state(states if self.config.state_velocity else states[:, :3]))
        out = self.head(torch.cat(parts, dim=-1))
        if self.config.action_space == "continuous":  # in action units
            steps = out.unflatten(1, (self.config.chunk, 3))
            return (steps * self.action_std + self.action_mean).flatten(1)
        return out

    def set_action_stats(self, actions: torch.Tensor) -> None:
        if self.config.action_space == "continuous":
            self.action_mean.copy_(actions.mean(0))
            self.action_std.copy_(actions.std(0).clamp_min(1e-3))

    def loss(
        self,
        out: torch.Tensor,
        actions: torch.Tensor,
        kind: str = "l2",
        mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Continuous: L2 between standardised actions, or Huber (delta 1 standard deviation:
        a frame far from the rest pulls linearly, not quadratically). Discrete: cross-entropy.
        ``actions``: (N, chunk, 3) or (N, chunk) targets (with chunk 1 also (N, 3) or (N,));
        ``mask`` (N, chunk): the steps that exist (a chunk runs past its demo's end), all by
        default. The mean over the steps that exist."""
        n, chunk = len(out), self.config.chunk
        if self.config.action_space == "continuous":
            err = (out.view(n, chunk, 3) - actions.view(n, chunk, 3)) / self.action_std
            if kind == "huber":  # x2: the same as L2 for errors under one std
                per = nn.functional.huber_loss(err, torch.zeros_like(err), reduction="none")
                per = 2 * per.sum(-1)
            else:
                per = err.pow(2).sum(-1)
        else:
            logits = out.view(n * chunk, -1)
            per = nn.functional.cross_entropy(logits, actions.reshape(-1).long(), reduction="none")
            per = per.view(n, chunk)
        if mask is None:
            return per.mean()
        mask = mask.to(per.dtype)
        return (per * mask).sum() / mask.sum().clamp_min(1.0)

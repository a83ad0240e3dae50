"""Frame encoders (paper 3.2.2): psi_I (image), psi_A (action), psi_S (gripper state) and the
MLP psi_E that maps their concatenation to a D-dimensional embedding."""

from __future__ import annotations

from pathlib import Path

import torch
from pydantic import Field
from torch import nn

from eil.choices import ActionKind, ActionNorm, Backbone, EncoderInputs
from eil.config import Strict
from eil.nets import image_backbone, prepare_images

Inputs = EncoderInputs


class EncoderConfig(Strict):
    """Architecture of an embedding network; stored in every checkpoint."""

    inputs: Inputs = "image-action"
    backbone: Backbone = "conv"
    action_space: ActionKind = "continuous"
    action_norm: ActionNorm = "unit"  # a checkpoint from before the option: unit vectors
    n_moves: int = 6
    image_size: int = Field(84, ge=16, le=1024)
    embed_dim: int = Field(32, ge=2, le=1024)
    action_dim: int = 32
    state_dim: int = 32
    hidden_dim: int = 256

    @property
    def uses_action(self) -> bool:
        return self.inputs in ("image-action", "image-action-state")

    @property
    def uses_state(self) -> bool:
        return self.inputs == "image-action-state"


class ActionEncoder(nn.Module):
    """psi_A: continuous actions, L2-normalised (``action_norm`` "unit", as the paper's
    released code) or as recorded ("step": in units of the action step, length at most 1),
    then Linear+ReLU; discrete moves get a learned embedding.

    "step" keeps the action's length, which a unit vector discards: a proportional expert
    heads the same way for a whole Reach demo and only its step shrinks, so the length is
    the action's one cue to progress, and a near-zero action normalised is a random
    direction."""

    def __init__(self, config: EncoderConfig):
        super().__init__()
        self.discrete = config.action_space == "discrete"
        self.unit = config.action_norm == "unit"
        if self.discrete:
            self.embed = nn.Embedding(config.n_moves, config.action_dim)
        else:
            self.linear = nn.Linear(3, config.action_dim)

    def forward(self, a: torch.Tensor) -> torch.Tensor:
        if self.discrete:
            return self.embed(a.long())
        if self.unit:
            a = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        return torch.relu(self.linear(a))


class Embedder(nn.Module):
    """(image, action, state) frames -> (N, D) embeddings."""

    def __init__(self, config: EncoderConfig, backbone_weights: Path | None = None):
        super().__init__()
        self.config = config
        self.image = image_backbone(config.backbone, backbone_weights)
        width = self.image.out_dim
        if config.uses_action:
            self.action = ActionEncoder(config)
            width += config.action_dim
        if config.uses_state:
            self.state = nn.Sequential(nn.Linear(6, config.state_dim), nn.ReLU())
            width += config.state_dim
        self.head = nn.Sequential(
            nn.Linear(width, config.hidden_dim),
            nn.ReLU(),
            nn.Linear(config.hidden_dim, config.embed_dim),
        )

    def forward(
        self,
        rgb: torch.Tensor,
        actions: torch.Tensor | None = None,
        states: torch.Tensor | None = None,
    ) -> torch.Tensor:
        parts = [self.image(prepare_images(rgb))]
        if self.config.uses_action:
            parts.append(self.action(actions))
        if self.config.uses_state:
            parts.append(self.state(states))
        return self.head(torch.cat(parts, dim=-1))

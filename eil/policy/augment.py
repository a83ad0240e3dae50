"""The policy's own training-time augmentation: the mirror image of a whole frame (image,
gripper state and action) for a scene that is symmetric. Crops and colour jitter of the
image alone, which the encoders use too, are ``eil.nets.augment``'s."""

from __future__ import annotations

import torch

# the discrete moves (eil.robots.actions.DISCRETE_MOVES) in a mirror: left and right swap
MIRRORED_MOVES = torch.tensor([0, 1, 3, 2, 4, 5])


def mirror(
    rgb: torch.Tensor, states: torch.Tensor, actions: torch.Tensor, gen: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Half of the frames (drawn from ``gen``) as seen in a mirror in the robot's xz plane:
    the image flipped left-right, y of the raw gripper state (N, 6: position, velocity) and
    of the actions (one per frame, or a chunk of them) negated, the left and right moves
    swapped. For a scene and a camera that are symmetric about that plane
    (``TaskConfig.mirror_symmetric``), a mirrored demo is another demo of the task, with the
    cube, the goal or the target on the other side."""
    flip = torch.rand(len(rgb), generator=gen) < 0.5
    rgb = torch.where(flip[:, None, None, None], rgb.flip(2), rgb)
    sign = torch.ones(states.shape[1])
    sign[[1, 4]] = -1
    states = torch.where(flip[:, None], states * sign, states)
    each = flip.view(-1, *[1] * (actions.ndim - 1))
    if actions.is_floating_point():  # continuous (N, 3) or chunks (N, chunk, 3)
        actions = torch.where(each, actions * torch.tensor([1.0, -1.0, 1.0]), actions)
    else:  # moves (N,) or (N, chunk)
        actions = torch.where(each, MIRRORED_MOVES[actions], actions)
    return rgb, states, actions

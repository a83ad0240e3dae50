"""Training-time augmentation for the policy, batched on tensors and drawn per frame from a
seeded generator: random resized crop (an affine zoom-and-shift resampled back to the input
size) and colour jitter (brightness, contrast, saturation) of the image; and the mirror image
of a whole frame (image, gripper state and action) for a scene that is symmetric."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def augment(
    rgb: torch.Tensor,
    gen: torch.Generator,
    min_scale: float = 0.8,
    jitter: float = 0.2,
) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, H, W, 3) uint8, augmented. ``min_scale``: the smallest
    crop's side, as a fraction of the image."""
    n = rgb.shape[0]
    x = rgb.permute(0, 3, 1, 2).float() / 255.0  # (N, 3, H, W)
    u = torch.rand(n, 6, generator=gen).to(x.device)
    # random resized crop: keep a square of side s (in [min_scale, 1]) at a random place
    s = min_scale + (1 - min_scale) * u[:, 0]
    tx, ty = (1 - s) * (2 * u[:, 1] - 1), (1 - s) * (2 * u[:, 2] - 1)
    theta = torch.zeros(n, 2, 3, device=x.device)
    theta[:, 0, 0], theta[:, 1, 1], theta[:, 0, 2], theta[:, 1, 2] = s, s, tx, ty
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    x = F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)
    # colour jitter: factors in [1 - jitter, 1 + jitter]
    b, c, sat = (1 + jitter * (2 * u[:, i] - 1)[:, None, None, None] for i in (3, 4, 5))
    x = x * b
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * c + mean
    grey = x.mean(dim=1, keepdim=True)
    x = (x - grey) * sat + grey
    return (x.clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1)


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

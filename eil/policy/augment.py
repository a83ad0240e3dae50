"""Training-time image augmentation for the policy, batched on tensors: random resized crop
(an affine zoom-and-shift resampled back to the input size) and colour jitter (brightness,
contrast, saturation), each drawn per image from a seeded generator."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def augment(
    rgb: torch.Tensor,
    gen: torch.Generator,
    min_scale: float = 0.8,
    jitter: float = 0.2,
) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, H, W, 3) uint8, augmented."""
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

"""Network pieces shared by the encoders (``eil/embed``) and the policies (``eil/policy``):
image preprocessing, training-time image augmentation, and the image backbones (a light conv
net with a spatial softmax, and torchvision's ResNet-18)."""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from eil import EilError


def prepare_images(rgb: torch.Tensor) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, 3, H, W) float in [-0.5, 0.5]."""
    return rgb.permute(0, 3, 1, 2).float().div(255.0).sub(0.5)


def augment(
    rgb: torch.Tensor,
    gen: torch.Generator,
    min_scale: float = 0.8,
    jitter: float = 0.2,
    groups: torch.Tensor | None = None,
) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, H, W, 3) uint8, augmented, batched on tensors and drawn from
    the seeded ``gen``: a random resized crop (an affine zoom-and-shift resampled back to the
    input size; ``min_scale``: the smallest crop's side, as a fraction of the image) and
    colour jitter (brightness, contrast, saturation, factors in [1 - jitter, 1 + jitter]).
    Each frame draws its own, or with ``groups`` (N,) ints from 0, the frames of a group
    share one draw: the frames of one video then move in the picture as they did."""
    n = rgb.shape[0]
    x = rgb.permute(0, 3, 1, 2).float() / 255.0  # (N, 3, H, W)
    if groups is None:
        u = torch.rand(n, 6, generator=gen)
    else:
        u = torch.rand(int(groups.max()) + 1, 6, generator=gen)[groups]
    u = u.to(x.device)
    # random resized crop: keep a square of side s (in [min_scale, 1]) at a random place
    s = min_scale + (1 - min_scale) * u[:, 0]
    tx, ty = (1 - s) * (2 * u[:, 1] - 1), (1 - s) * (2 * u[:, 2] - 1)
    theta = torch.zeros(n, 2, 3, device=x.device)
    theta[:, 0, 0], theta[:, 1, 1], theta[:, 0, 2], theta[:, 1, 2] = s, s, tx, ty
    grid = F.affine_grid(theta, list(x.shape), align_corners=False)
    x = F.grid_sample(x, grid, mode="bilinear", padding_mode="border", align_corners=False)
    b, c, sat = (1 + jitter * (2 * u[:, i] - 1)[:, None, None, None] for i in (3, 4, 5))
    x = x * b
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = (x - mean) * c + mean
    grey = x.mean(dim=1, keepdim=True)
    x = (x - grey) * sat + grey
    return (x.clamp(0, 1) * 255).round().to(torch.uint8).permute(0, 2, 3, 1)


def image_backbone(name: str, weights: Path | None = None) -> nn.Module:
    """``conv`` (light, fast on CPU) or ``resnet18`` (torchvision); both have ``out_dim``."""
    if name == "conv":
        return ConvBackbone()
    if name == "resnet18":
        return resnet18_backbone(weights)
    raise EilError(f"unknown backbone {name!r} (choose conv or resnet18)")


class SpatialSoftmax(nn.Module):
    """(N, C, H, W) feature maps -> (N, 2C) expected image coordinates of each channel
    (Levine et al. 2016): keeps *where* things are, which global pooling throws away."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, c, h, w = x.shape
        attn = torch.softmax(x.flatten(2), dim=-1).view(n, c, h, w)
        ys = torch.linspace(-1, 1, h, device=x.device, dtype=x.dtype)
        xs = torch.linspace(-1, 1, w, device=x.device, dtype=x.dtype)
        return torch.cat([(attn.sum(2) * xs).sum(-1), (attn.sum(3) * ys).sum(-1)], dim=1)


class ConvBackbone(nn.Module):
    """A light conv net (strided convs, GroupNorm) with a spatial-softmax head that trains
    fast on CPU: 128 features (x, y of 64 learned keypoints)."""

    out_dim = 128

    def __init__(self):
        super().__init__()

        def block(cin, cout, k, stride):
            return [nn.Conv2d(cin, cout, k, stride, k // 2), nn.GroupNorm(8, cout), nn.ReLU()]

        self.net = nn.Sequential(
            *block(3, 32, 5, 2),
            *block(32, 64, 3, 2),
            *block(64, 64, 3, 1),
            nn.Conv2d(64, 64, 3, 1, 1),
            SpatialSoftmax(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def resnet18_backbone(weights: Path | None = None) -> nn.Module:
    """torchvision ResNet-18 without its classifier (512 features), random init unless a
    local ``weights`` state-dict file is given (nothing is downloaded)."""
    import torchvision

    net = torchvision.models.resnet18(weights=None)
    if weights is not None:
        try:
            state = torch.load(weights, map_location="cpu", weights_only=True)
        except OSError as err:
            raise EilError(f"cannot read ResNet-18 weights {weights}: {err.strerror}") from None
        except Exception as err:  # empty, truncated, pickle garbage, not a torch file
            kind = type(err).__name__
            raise EilError(f"{weights}: not a readable torch weights file ({kind})") from None
        if not isinstance(state, dict):
            raise EilError(f"{weights}: not a state dict (got {type(state).__name__})")
        try:
            missing, _ = net.load_state_dict(state, strict=False)
        except RuntimeError:  # tensors of other shapes
            raise EilError(f"{weights}: not ResNet-18 weights (tensor shapes differ)") from None
        if any(not k.startswith("fc.") for k in missing):
            raise EilError(f"{weights}: not ResNet-18 weights (missing {missing[:3]})")
    net.fc = nn.Identity()
    net.out_dim = 512
    return net

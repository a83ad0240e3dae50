"""Network pieces shared by the encoders (``eil/embed``) and the policies (``eil/policy``):
image preprocessing and the image backbones (a light conv net with a spatial softmax, and
torchvision's ResNet-18)."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from eil import EilError


def prepare_images(rgb: torch.Tensor) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, 3, H, W) float in [-0.5, 0.5]."""
    return rgb.permute(0, 3, 1, 2).float().div(255.0).sub(0.5)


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

"""Self-describing encoder checkpoints: architecture, training config, data spec, state
normalisation, step; loaded with ``weights_only=True`` (no arbitrary code)."""

from __future__ import annotations

from pathlib import Path

import torch

from eil import __version__
from eil import checkpoint as files
from eil.embed.encoders import Embedder, EncoderConfig

FORMAT = "eil-encoder/1"


def save(
    path: Path,
    *,
    model: Embedder,
    step: int,
    train_config: dict,
    state_mean,
    state_std,
    data: dict,
    optimizer=None,
    generator: torch.Generator | None = None,
    extra: dict | None = None,
) -> Path:
    """Write atomically (a crash never leaves half a file)."""
    blob = {
        "format": FORMAT,
        "eil_version": __version__,
        "encoder_config": model.config.model_dump(mode="json"),
        "train_config": train_config,
        "data": data,
        "step": int(step),
        "state_mean": state_mean.detach().cpu(),
        "state_std": state_std.detach().cpu(),
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }
    if optimizer is not None:
        blob["optimizer"] = optimizer.state_dict()
    if generator is not None:
        blob["generator"] = generator.get_state()
    blob.update(extra or {})
    return files.write(path, blob)


def load_blob(path: Path) -> dict:
    return files.read(path, FORMAT, "encoder", "encoder.pt")


def load_model(path: Path, device: str = "cpu") -> tuple[Embedder, dict]:
    return model_from_blob(load_blob(path), device)


def model_from_blob(blob: dict, device: str = "cpu") -> tuple[Embedder, dict]:
    config = EncoderConfig.model_validate(blob["encoder_config"])
    model = Embedder(config)
    model.load_state_dict(blob["model"])
    return model.to(device).eval(), blob

"""Self-describing encoder checkpoints: architecture, training config, data spec, state
normalisation, step; loaded with ``weights_only=True`` (no arbitrary code)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from eil import EilError, __version__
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
    """Write atomically (temporary file + rename), so a crash never leaves half a file."""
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
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    torch.save(blob, tmp)
    os.replace(tmp, path)
    return path


def load_blob(path: Path) -> dict:
    path = Path(path)
    if path.is_dir():
        path = path / "encoder.pt"
    if not path.is_file():
        raise EilError(f"encoder checkpoint not found: {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated zip, pickle garbage, wrong file type
        raise EilError(f"{path}: truncated or corrupt checkpoint ({type(err).__name__})") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise EilError(f"{path}: not an eil encoder checkpoint")
    blob["path"] = str(path)
    return blob


def load_model(path: Path, device: str = "cpu") -> tuple[Embedder, dict]:
    blob = load_blob(path)
    config = EncoderConfig.model_validate(blob["encoder_config"])
    model = Embedder(config)
    model.load_state_dict(blob["model"])
    return model.to(device).eval(), blob

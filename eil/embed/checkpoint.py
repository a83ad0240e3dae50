"""Self-describing encoder checkpoints: architecture, training config, data spec, state
normalisation, step; loaded with ``weights_only=True`` (no arbitrary code)."""

from __future__ import annotations

from pathlib import Path

import torch

from eil import EilError, __version__
from eil import checkpoint as files
from eil.config import validate
from eil.embed.encoders import Embedder, EncoderConfig

FORMAT = "eil-encoder/1"
# what every reader of an encoder checkpoint uses, and what resuming its training adds
KEYS = ("encoder_config", "model", "state_mean", "state_std")
RESUME_KEYS = ("optimizer", "generator", "step")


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


def load_blob(path: Path, required: tuple[str, ...] = KEYS) -> dict:
    """The encoder checkpoint at ``path``, refused unless it holds ``required`` (resuming
    training needs ``KEYS + RESUME_KEYS``)."""
    return files.read(path, FORMAT, "encoder", "encoder.pt", required=required)


def load_model(path: Path, device: str = "cpu") -> tuple[Embedder, dict]:
    return model_from_blob(load_blob(path), device)


def model_from_blob(blob: dict, device: str = "cpu") -> tuple[Embedder, dict]:
    """The encoder a checkpoint blob describes (also one carried inside a temporal head's
    checkpoint, hence the key check here too)."""
    where = f"{blob.get('path', 'checkpoint')}: encoder"
    files.check_keys(blob, KEYS, where)
    config = validate(EncoderConfig, blob["encoder_config"], f"{where} config")
    model = Embedder(config)
    try:
        model.load_state_dict(blob["model"])
    except (RuntimeError, TypeError, AttributeError) as err:
        first = str(err).strip().splitlines()[0]
        raise EilError(f"{where} weights do not fit its config ({first})") from None
    return model.to(device).eval(), blob

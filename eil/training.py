"""Small pieces both trainers (embeddings, policies) share: device choice, loss plots."""

from __future__ import annotations

from pathlib import Path

import torch

from eil import EilError


def resolve_device(name: str) -> str:
    if name == "cuda" and not torch.cuda.is_available():
        raise EilError("--device cuda: no CUDA device is available")
    return (
        "cuda"
        if name == "auto" and torch.cuda.is_available()
        else ("cpu" if name == "auto" else name)
    )


def plot_history(history: dict, out: Path, curves: dict[str, str], ylim=None) -> None:
    """Training loss (left) and the validation ``curves`` (label -> key of history["val"])."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    steps, losses = zip(*history["loss"], strict=True) if history["loss"] else ((), ())
    axes[0].plot(steps, losses, lw=0.8)
    axes[0].set(xlabel="step", ylabel="loss", title="training loss")
    for label, key in curves.items():
        val = [v for v in history["val"] if key in v]
        if val:
            axes[1].plot([v["step"] for v in val], [v[key] for v in val], label=label)
    if any(key in v for v in history["val"] for key in curves.values()):
        axes[1].legend()
    axes[1].set(xlabel="step", title="validation (held-out demos)")
    if ylim is not None:
        axes[1].set_ylim(*ylim)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)

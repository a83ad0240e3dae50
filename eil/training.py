"""Small pieces both trainers (embeddings, policies) share: device choice, loss plots."""

from __future__ import annotations

from collections.abc import Callable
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
    """Training loss (left) and the validation ``curves`` (label -> key of history["val"]);
    with no curves, the loss alone."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2 if curves else 1, figsize=(9 if curves else 5, 3.2))
    axes = axes if curves else [axes]
    steps, losses = zip(*history["loss"], strict=True) if history["loss"] else ((), ())
    axes[0].plot(steps, losses, lw=0.8)
    axes[0].set(xlabel="step", ylabel="loss", title="training loss")
    for label, key in curves.items():
        val = [v for v in history["val"] if key in v]
        if val:
            axes[1].plot([v["step"] for v in val], [v[key] for v in val], label=label)
    if curves:
        if any(key in v for v in history["val"] for key in curves.values()):
            axes[1].legend()
        axes[1].set(xlabel="step", title="validation (held-out demos)")
        if ylim is not None:
            axes[1].set_ylim(*ylim)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def run_training(
    cfg,
    out: Path,
    *,
    force: bool,
    resume: bool,
    length_key: str,
    make_trainer: Callable,
    last_checkpoint: Callable[[Path], Path | None],
    callback: Callable | None,
) -> dict:
    """The bootstrap both trainers share: join torchrun's process group (if any); on resume,
    continue the saved config (its length ``length_key`` may grow); check the inputs by
    building the trainer *before* any folder exists; rank 0 alone creates and writes the run
    folder; restore the last checkpoint; fit."""
    from eil import distributed as dist
    from eil.runs import RunDir

    world = dist.init(resolve_device(cfg.device))
    try:
        if resume:
            saved = type(cfg).model_validate(RunDir(out, resume=True).read_json("config.json"))
            given = [v for v in (getattr(cfg, length_key), getattr(saved, length_key)) if v]
            cfg = saved.model_copy(update={length_key: max(given) if given else None})
        torch.use_deterministic_algorithms(True, warn_only=True)
        trainer = make_trainer(cfg, world)  # bad data fails here, before any folder exists
        if world.main:
            trainer.run = RunDir(out, force=force, resume=resume)
        dist.barrier(world)
        if resume:
            ckpt = last_checkpoint(Path(out))
            if ckpt is None:
                raise EilError(f"--resume: no checkpoint in {out}")
            trainer.resume_from(ckpt)
            if trainer.run is not None:
                trainer.run.log(f"resumed from {ckpt.name}")
        if trainer.run is not None:
            trainer.run.write_json("config.json", cfg.model_dump(mode="json"))
        return trainer.fit(callback)
    finally:
        dist.shutdown(world)

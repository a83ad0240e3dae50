"""What the trainers (embeddings, policies, the temporal head) share: device choice, loss plots,
the finite-loss check, and the run bootstrap with its resume checks."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import torch

from eil import EilError
from eil import distributed as dist
from eil.config import validate
from eil.files import checksum
from eil.runs import RunDir, read_json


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


def check_finite(loss: float, step: int, what: str) -> float:
    """A non-finite training loss stops the run: the step it happened at, and the usual
    causes (no checkpoint after it is written, so the last good one stays the last)."""
    if not math.isfinite(loss):
        raise EilError(
            f"{what}: the loss is {loss} at step {step}; stopped (non-finite inputs in the "
            "data, or a learning rate too large)"
        )
    return loss


def absolute_paths(cfg):
    """``cfg`` with every path field absolute, so a stored config (and ``--resume``) does
    not depend on the folder a command was started from."""
    paths = {k: Path(v).absolute() for k, v in cfg if isinstance(v, Path)}
    return cfg.model_copy(update=paths)


def _input_files(cfg) -> dict[str, Path]:
    return {k: v for k, v in cfg if isinstance(v, Path) and v.is_file()}


def _resume_config(cfg, saved, given: set[str] | None, length_key: str):
    """The run's stored config, continued: its length may grow, the device may change; an
    option given now that differs from the stored one is refused, named (``given``: the
    options the user set explicitly; None: every field counts)."""
    free = {length_key, "device"}
    names = set(type(cfg).model_fields) if given is None else given & set(type(cfg).model_fields)
    conflicts = sorted(
        f"{k} (stored {getattr(saved, k)!s}, given {getattr(cfg, k)!s})"
        for k in names - free
        if getattr(cfg, k) != getattr(saved, k)
    )
    if conflicts:
        raise EilError(
            "--resume continues the stored run, whose options differ from those given: "
            + "; ".join(conflicts)
            + " (drop them, or start a new run)"
        )
    lengths = [v for v in (getattr(cfg, length_key), getattr(saved, length_key)) if v]
    return saved.model_copy(
        update={length_key: max(lengths) if lengths else None, "device": cfg.device}
    )


def _check_inputs_unchanged(out: Path, cfg) -> None:
    inputs = Path(out) / "inputs.json"
    stored = read_json(inputs) if inputs.exists() else {}
    for key, path in _input_files(cfg).items():
        if key in stored and stored[key]["sha256"] != checksum(path):
            raise EilError(
                f"--resume: {path} ({key}) changed since the run started (sha256 "
                f"{stored[key]['sha256'][:12]}... then, {checksum(path)[:12]}... now); "
                "start a new run"
            )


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
    given: set[str] | None = None,
) -> dict:
    """The bootstrap both trainers share: join torchrun's process group (if any); on resume,
    continue the saved config (refusing conflicting options and changed inputs); check the
    inputs by building the trainer *before* any folder exists; rank 0 alone creates, locks
    and writes the run folder; restore the last checkpoint; fit; mark the run complete."""
    if force and resume:
        raise EilError("--force and --resume exclude each other")
    world = dist.init(resolve_device(cfg.device))
    cfg = absolute_paths(cfg)
    run = None
    try:
        if resume:  # checked before the folder is opened: a refused resume changes nothing
            if not (Path(out).is_dir() and any(Path(out).iterdir())):
                raise EilError(f"--resume: {out} holds no run to resume")
            stored = read_json(Path(out) / "config.json")
            saved = absolute_paths(validate(type(cfg), stored, f"{out}/config.json"))
            cfg = _resume_config(cfg, saved, given, length_key)
            _check_inputs_unchanged(out, cfg)
            run = RunDir(out, resume=True) if world.main else None
        torch.use_deterministic_algorithms(True, warn_only=True)
        trainer = make_trainer(cfg, world)  # bad data fails here, before any folder exists
        if world.main and run is None:
            run = RunDir(out, force=force, inputs=_input_files(cfg).values())
        trainer.run = run
        dist.barrier(world)
        if resume:
            ckpt = last_checkpoint(Path(out))
            if ckpt is None:
                raise EilError(f"--resume: no checkpoint in {out}")
            trainer.resume_from(ckpt)
            if run is not None:
                run.log(f"resumed from {ckpt.name}")
        if run is not None:
            run.write_json("config.json", cfg.model_dump(mode="json"))
            if not resume:
                files = _input_files(cfg).items()
                sums = {k: {"path": str(p), "sha256": checksum(p)} for k, p in files}
                run.write_json("inputs.json", sums)
        metrics = trainer.fit(callback)
        if run is not None:
            run.mark_complete()
        return metrics
    finally:
        if run is not None:
            run.close()
        dist.shutdown(world)

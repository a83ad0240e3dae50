"""The one training loop, shared by the three trainers (the embeddings, the policies, the
temporal head), and what they share around it: device choice, loss plots, the finite-loss
check, and the run bootstrap with its resume checks.

A trainer supplies only what is its own (``Trainer``): the loss of its next batch, its
validation, its checkpoint, its final artifacts and metrics, and when to validate and
checkpoint (``LoopConfig``). ``fit`` does the rest, the same for all three: the updates and
their count, the finite-loss check, periodic validation, periodic and best checkpoints, the
loss history, the progress callback, DDP around the trainer's model. ``run_training`` runs
``fit`` in a run folder: torchrun's process group, resume, the stored config and inputs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol

import numpy as np
import torch
from matplotlib.figure import Figure

from eil import EilError
from eil import distributed as dist
from eil.config import validate
from eil.files import checksum
from eil.runs import RunDir, read_json


@dataclass(frozen=True)
class LoopConfig:
    """When ``fit`` validates and checkpoints, and what it names.

    It validates (a trainer that does) every ``eval_every`` updates, at the end of each of
    the trainer's epochs, and after the last update; it checkpoints every
    ``checkpoint_every`` updates (None: at each validation) and after the last update.
    ``checkpoint`` names the file, one per checkpoint when it holds ``{step}``, else one
    replaced each time; ``best`` (if given) is also written at each validation whose score
    (the validation's ``score`` key, else the training loss) is the lowest so far. The
    loss curve has a point per update, or per validation (the mean loss since the one
    before, averaged over the ranks)."""

    what: str  # the training, as its errors name it
    steps: int  # the updates in all
    validates: bool = True
    eval_every: int | None = None
    checkpoint_every: int | None = None
    checkpoint: str = "checkpoint_{step:06d}.pt"
    best: str | None = None
    score: str = "val_loss"
    loss_per: Literal["update", "validation"] = "update"
    curves: dict[str, str] = field(default_factory=dict)  # plot_history's validation curves
    ylim: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("steps", "eval_every", "checkpoint_every"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise EilError(f"{self.what}: {name} is {value}; it must be at least 1")
        if not self.validates and (self.best is not None or self.loss_per == "validation"):
            raise EilError(
                f"{self.what}: a best checkpoint and a loss per validation need "
                "a trainer that validates"
            )

    def validation_due(self, step: int, epoch_end: bool) -> bool:
        every = self.eval_every is not None and step % self.eval_every == 0
        return self.validates and (every or epoch_end or step == self.steps)

    def checkpoint_due(self, step: int, validated: bool) -> bool:
        if step == self.steps:
            return True
        if self.checkpoint_every is None:
            return validated
        return step % self.checkpoint_every == 0

    def last_checkpoint(self, folder: Path) -> Path | None:
        """The checkpoint a resume continues from: the latest one in ``folder``."""
        if "{step" not in self.checkpoint:
            path = Path(folder) / self.checkpoint
            return path if path.is_file() else None
        prefix = self.checkpoint.split("{")[0]
        ckpts = sorted(Path(folder).glob(f"{prefix}*{Path(self.checkpoint).suffix}"))
        return ckpts[-1] if ckpts else None


class Trainer(Protocol):
    """What a trainer supplies to ``fit``: what is its own. ``step`` (the updates so far)
    and ``best`` (the best score so far, with ``LoopConfig.best``) are advanced by ``fit``
    and kept in the trainer's checkpoint."""

    loop: LoopConfig
    run: RunDir | None  # its run folder on rank 0, None on the other ranks
    world: dist.World
    model: torch.nn.Module  # what DDP wraps, and what is switched to training mode
    opt: torch.optim.Optimizer
    sched: torch.optim.lr_scheduler.LRScheduler | None  # stepped after every update
    step: int
    best: float

    def loss(self, model: torch.nn.Module) -> tuple[torch.Tensor, bool]:
        """The loss of the next batch through ``model`` (``self.model``, DDP-wrapped under
        torchrun), and whether that batch ends an epoch (no epochs: always False)."""

    def validate(self) -> dict:
        """Metrics on the held-out data (rank 0 only), and labels of the point (its epoch)."""

    def save(self, path: Path) -> None:
        """Write a checkpoint that ``resume_from`` continues from."""

    def resume_from(self, path: Path) -> None: ...

    def finish(self, history: dict, seconds: float, updates: int) -> dict:
        """After the last update: the final artifacts (rank 0) and the run's metrics
        (``updates``: those made by this process, for the throughput)."""


Progress = Callable[[Trainer, float], None]  # after each update: the trainer, its loss


def fit(trainer: Trainer, on_update: Progress | None = None) -> dict:
    """Train ``trainer`` from where it stands (``trainer.step``: 0, or where a resumed
    checkpoint left off) to ``trainer.loop.steps`` updates; returns its metrics. Every rank
    trains on its own batches; rank 0 alone (the one with a run folder) validates and writes."""
    loop, run = trainer.loop, trainer.run
    model = dist.wrap(trainer.model, trainer.world)
    history = _history(run, loop)
    since: list[float] = []  # the training losses since the last validation
    trainer.model.train()
    t0, start = time.perf_counter(), trainer.step
    while trainer.step < loop.steps:
        loss, epoch_end = trainer.loss(model)
        value = check_finite(loss.item(), trainer.step + 1, loop.what)
        trainer.opt.zero_grad()
        loss.backward()
        trainer.opt.step()
        if trainer.sched is not None:
            trainer.sched.step()
        trainer.step += 1
        since.append(value)
        if loop.loss_per == "update":
            history["loss"].append([trainer.step, value])
        if on_update is not None:
            on_update(trainer, value)
        validated = loop.validation_due(trainer.step, epoch_end)
        if validated:
            _validate(trainer, history, since)
            since = []
        if run is not None and loop.checkpoint_due(trainer.step, validated):
            trainer.save(run.file(loop.checkpoint.format(step=trainer.step)))
            run.write_json("history.json", history)
    metrics = trainer.finish(history, time.perf_counter() - t0, trainer.step - start)
    if run is not None:
        run.write_json("history.json", history)
        run.write_json("metrics.json", metrics)
        plot_history(history, run.file("loss.png"), loop.curves, loop.ylim)
    return metrics


def _history(run: RunDir | None, loop: LoopConfig) -> dict:
    """The loss curve and validations so far: a resumed run's, else empty."""
    if run is not None and run.file("history.json").exists():
        return run.read_json("history.json")
    return {"loss": [], "val": []} if loop.validates else {"loss": []}


def _validate(trainer: Trainer, history: dict, since: list[float]) -> None:
    """A validation point: the loss curve's point (a collective under torchrun, so on every
    rank), then on rank 0 the held-out metrics, the log line and the best checkpoint."""
    loop, run, step = trainer.loop, trainer.run, trainer.step
    loss = since[-1]
    if loop.loss_per == "validation":
        loss = dist.mean(float(np.mean(since)), trainer.world)
        history["loss"].append([step, loss])
    if run is None:
        return
    val = trainer.validate()
    history["val"].append({"step": step, **val})
    run.log(f"step {step} loss {loss:.4f} val {val}")
    if loop.best is not None:
        score = val.get(loop.score, loss)
        improved = score < trainer.best
        trainer.best = min(trainer.best, score)
        if improved:
            trainer.save(run.file(loop.best))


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
    fig = Figure(figsize=(9 if curves else 5, 3.2))
    axes = fig.subplots(1, 2 if curves else 1)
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


def _device(cfg) -> str:
    """The config's device; a trainer without the option (the temporal head) runs on CPU."""
    return getattr(cfg, "device", "cpu")


def as_options_now(model, stored: dict, where: str) -> dict:
    """A stored config in today's options: less those its trainer no longer has
    (``model.retired``: each one's value, the only one it ever ran with, so dropping it
    changes nothing; one stored with another value is refused), and with those added since
    at the value every run before them had (``model.introduced``), not today's default."""
    retired = getattr(model, "retired", {})
    for key, value in retired.items():
        if key in stored and stored[key] != value:
            raise EilError(
                f"{where}: {key} {stored[key]!r} is no longer an option (training now always "
                f"uses {value!r}); start a new run"
            )
    added = {k: v for k, v in getattr(model, "introduced", {}).items() if k not in stored}
    return {**{k: v for k, v in stored.items() if k not in retired}, **added}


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
    update = {length_key: max(lengths) if lengths else None}
    if "device" in type(cfg).model_fields:
        update["device"] = cfg.device
    return saved.model_copy(update=update)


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


def _stored_config(cfg, out: Path, given: set[str] | None, length_key: str):
    """``--resume``: the run's stored config, continued (checked before the folder is
    opened, so a refused resume changes nothing)."""
    if not (Path(out).is_dir() and any(Path(out).iterdir())):
        raise EilError(f"--resume: {out} holds no run to resume")
    where = f"{out}/config.json"
    stored = as_options_now(type(cfg), read_json(Path(out) / "config.json"), where)
    saved = absolute_paths(validate(type(cfg), stored, where))
    cfg = _resume_config(cfg, saved, given, length_key)
    _check_inputs_unchanged(out, cfg)
    return cfg


def _resume(trainer: Trainer, out: Path, run: RunDir | None) -> None:
    ckpt = trainer.loop.last_checkpoint(Path(out))
    if ckpt is None:
        raise EilError(f"--resume: no checkpoint in {out}")
    trainer.resume_from(ckpt)
    if run is not None:
        run.log(f"resumed from {ckpt.name}")


def run_training(
    cfg,
    out: Path,
    *,
    force: bool,
    resume: bool,
    length_key: str,
    make_trainer: Callable[..., Trainer],
    callback: Progress | None,
    given: set[str] | None = None,
) -> dict:
    """The bootstrap the trainers share: join torchrun's process group (if any); on resume,
    continue the saved config (refusing conflicting options and changed inputs); check the
    inputs by building the trainer *before* any folder exists; rank 0 alone creates, locks
    and writes the run folder; restore the last checkpoint; ``fit``; mark the run complete."""
    if force and resume:
        raise EilError("--force and --resume exclude each other")
    world = dist.init(resolve_device(_device(cfg)))
    cfg = absolute_paths(cfg)
    run = None
    try:
        if resume:
            cfg = _stored_config(cfg, out, given, length_key)
            run = RunDir(out, resume=True) if world.main else None
        torch.use_deterministic_algorithms(True, warn_only=True)
        trainer = make_trainer(cfg, world)  # bad data fails here, before any folder exists
        if world.main and run is None:  # force never deletes a folder holding an input
            run = RunDir(out, force=force, inputs=[v for _, v in cfg if isinstance(v, Path)])
        trainer.run = run
        dist.barrier(world)
        if resume:
            _resume(trainer, out, run)
        if run is not None:
            run.write_json("config.json", cfg.model_dump(mode="json"))
            if not resume:
                files = _input_files(cfg).items()
                sums = {k: {"path": str(p), "sha256": checksum(p)} for k, p in files}
                run.write_json("inputs.json", sums)
        metrics = fit(trainer, callback)
        if run is not None:
            run.mark_complete()
        return metrics
    finally:
        if run is not None:
            run.close()
        dist.shutdown(world)

"""A temporal head: a causal GRU over an encoder's frame embeddings, for alignment.

A frame encoder sees one frame. Some of what tells task progress apart from an extraneous
stretch is not in any one frame: in Push, coming back down from an upward excursion looks
like the first approach to the cube, and only the demo's past says that the gripper has
already been at the table. The head reads a demo's frame embeddings (and, by choice, the
gripper state) in time order and is trained to regress one of the self-supervised targets
of ``eil/embed/targets.py`` (from the recorded gripper positions, never labels) at every
frame. Its outputs, one ``(T, width)`` array per demo, are the demo's embeddings for UVA.

The GRU runs forward only, so a frame's output depends on that frame and the ones before
it. The head is fitted on the demos it will align (no labels are used, so that is allowed:
it is self-supervised), and scored on held-out demos when given.

``temporal.pt`` carries the frame encoder's own checkpoint, so a temporal run is an encoder
run: ``eil embed encode --encoder RUN`` and ``eil align --encoder RUN`` take it as they take
an ``eil embed train`` run.

The training loop (checkpoints every ``CHECKPOINT_EVERY`` updates, resume, data-parallel
under torchrun) is ``eil.training``'s; this module gives its batches and its final artifacts.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from matplotlib.figure import Figure
from pydantic import Field

from eil import EilError, __version__
from eil import checkpoint as files
from eil import distributed as dist
from eil.choices import TemporalInputs
from eil.config import Strict
from eil.data.dataset import Dataset
from eil.embed.data import check_compatible, dataset_spec
from eil.embed.encode import encode, load_checked
from eil.embed.head import (
    FILE,
    FORMAT,
    TemporalHead,
    apply_head,
    demo_states,
    head_inputs,
    is_temporal,
)
from eil.embed.targets import TargetName, aux_target, target_parts, target_width
from eil.files import checksum
from eil.runs import RunDir
from eil.training import LoopConfig, run_training

BATCH_DEMOS = 16  # demos per batch (all of them, for fewer)
CHECKPOINT_EVERY = 500  # updates between the checkpoints a resume continues from


class TemporalConfig(Strict):
    encoder: Path  # the frame encoder's run folder or .pt
    data: Path  # the demos to fit the head on (those to be aligned)
    val_data: Path | None = None  # demos to score the fit on (RMSE only)
    target: TargetName = "contact"
    # what the GRU reads each frame: the frame embedding, the gripper state (position and
    # velocity, standardised), or both
    inputs: TemporalInputs = "embedding-state"
    hidden: int = Field(64, ge=1)
    steps: int = Field(1500, ge=1)
    lr: float = Field(3e-3, gt=0)
    contact_height_m: float = Field(0.035, gt=0)  # target contact: the table's height
    seed: int = 0

    # options that are fixed now, with the value each is fixed at: an earlier run's
    # config.json may still name them (a resume drops them: eil.training.as_options_now)
    retired: ClassVar[dict] = {"batch_demos": BATCH_DEMOS}


def _targets(cfg: TemporalConfig, states: list[np.ndarray]) -> list[torch.Tensor]:
    out = []
    for s in states:
        pos = torch.from_numpy(s[:, :3])
        out.append(aux_target(cfg.target, pos, torch.arange(len(s)), cfg.contact_height_m))
    return out


def _padded(seqs: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    x = torch.nn.utils.rnn.pad_sequence(seqs, batch_first=True)
    lengths = torch.tensor([len(s) for s in seqs])
    return x, torch.arange(x.shape[1])[None, :] < lengths[:, None]


def _rmse(pred: list[np.ndarray], target: list[torch.Tensor]) -> list[float]:
    err = np.concatenate([p - t.numpy() for p, t in zip(pred, target, strict=True)])
    return np.sqrt((err**2).mean(0)).tolist()


def train_temporal(
    cfg: TemporalConfig,
    out: Path,
    *,
    force: bool = False,
    resume: bool = False,
    on_step: Callable[[int, float], None] | None = None,
    given: set[str] | None = None,
) -> dict:
    """Fit a temporal head on ``cfg.data`` into the run folder ``out``; returns metrics.
    ``resume`` continues a stopped run from its last checkpoint (to the stored or the
    given ``steps``, the larger); ``given``: the options set explicitly, which a resume
    compares with the stored ones (None: all of them)."""
    return run_training(
        cfg,
        out,
        force=force,
        resume=resume,
        given=given,
        length_key="steps",
        make_trainer=lambda c, world: TemporalTrainer(c, None, world),
        callback=None if on_step is None else lambda t, value: on_step(t.step, value),
    )


def _checked_encoder(cfg: TemporalConfig) -> tuple:
    """The frame encoder (``load_checked``), after checking the inputs fit it."""
    for path in (cfg.data, cfg.val_data):
        if path is not None and not Path(path).is_file():
            raise EilError(f"{path}: no such file")
    if is_temporal(cfg.encoder):
        raise EilError(f"{cfg.encoder}: is a temporal run; give the frame encoder it was fitted on")
    loaded = load_checked(cfg.encoder, cfg.data)
    if cfg.val_data is not None:
        where = f"encoder {loaded[1]['path']}"
        task = (loaded[1].get("data") or {}).get("task")
        check_compatible(loaded[0].config, cfg.val_data, dataset_spec(cfg.val_data), where, task)
    return loaded


class TemporalTrainer:
    """A temporal head's fit, as ``eil.training.fit`` runs it: batches of whole demos (their
    frame embeddings computed once, here), no validation during the fit (``val_data`` is
    scored at the end)."""

    def __init__(self, cfg: TemporalConfig, run: RunDir | None, world: dist.World):
        self.cfg, self.run, self.world = cfg, run, world
        self.loaded = _checked_encoder(cfg)
        self.encoder_sha256 = checksum(Path(self.loaded[1]["path"]))
        self.states = demo_states(cfg.data)
        if len(self.states) < 2:
            raise EilError(f"{cfg.data}: needs at least 2 demos, got {len(self.states)}")
        embs = encode(cfg.encoder, cfg.data, loaded=self.loaded)
        allstates = np.concatenate(self.states)
        self.mean, self.std = allstates.mean(0), np.maximum(allstates.std(0), 1e-6)
        self.seqs = head_inputs(cfg.inputs, embs, self.states, self.mean, self.std)
        self.targets = _targets(cfg, self.states)
        # padding comes after each demo's last frame, and the GRU is causal: it never reaches
        # the output of a real frame (and the loss leaves padded frames out)
        self.x, self.valid = _padded(self.seqs)
        self.y, _ = _padded(self.targets)
        torch.manual_seed(cfg.seed)  # the same initial weights on every rank
        self.gen = torch.Generator().manual_seed(cfg.seed + 7919 * world.rank)  # own batches
        self.model = TemporalHead(self.x.shape[2], cfg.hidden, target_width(cfg.target))
        self.opt = torch.optim.Adam(self.model.parameters(), lr=cfg.lr)
        self.sched = None
        self.step = 0
        self.loop = LoopConfig(
            what="temporal head training",
            steps=cfg.steps,
            validates=False,
            checkpoint_every=CHECKPOINT_EVERY,
        )

    def loss(self, model: torch.nn.Module) -> tuple[torch.Tensor, bool]:
        idx = torch.randperm(len(self.seqs), generator=self.gen)[:BATCH_DEMOS]
        m = self.valid[idx]
        sq = ((model(self.x[idx]) - self.y[idx]) ** 2).sum(-1)
        return (sq * m).sum() / m.sum(), False

    def validate(self) -> dict:
        return {}

    def save(self, path: Path) -> None:
        """A checkpoint to resume from: the head and the fit's state (``temporal.pt``, the
        run's artifact, is written at the end)."""
        blob = {
            "format": FORMAT,
            "eil_version": __version__,
            "config": self.cfg.model_dump(mode="json"),
            "step": self.step,
            "head": {k: v.detach().clone() for k, v in self.model.state_dict().items()},
            "optimizer": self.opt.state_dict(),
            "generator": self.gen.get_state(),
            "encoder_sha256": self.encoder_sha256,
        }
        files.write(path, blob)

    def resume_from(self, path: Path) -> None:
        keys = ("step", "head", "optimizer", "generator", "encoder_sha256")
        blob = files.read(path, FORMAT, "temporal head", path.name, required=keys)
        if blob["encoder_sha256"] != self.encoder_sha256:
            raise EilError(
                f"--resume: the encoder {self.loaded[1]['path']} changed since the run started "
                f"(sha256 {blob['encoder_sha256'][:12]}... then, {self.encoder_sha256[:12]}... "
                "now); start a new run"
            )
        self.model.load_state_dict(blob["head"])
        self.opt.load_state_dict(blob["optimizer"])
        self.gen.set_state(blob["generator"])
        self.step = blob["step"]

    def finish(self, history: dict, seconds: float, updates: int) -> dict:
        """``temporal.pt`` and the plot of the fit (rank 0), and the metrics: the fit's RMSE,
        and the held-out demos' with ``val_data``."""
        cfg, run = self.cfg, self.run
        fitted = apply_head(self.model, self.seqs)
        metrics = {
            "steps": self.step,
            "train_seconds": seconds,
            "final_loss": history["loss"][-1][1],
            "demos": len(self.seqs),
            "target_std": np.concatenate([t.numpy() for t in self.targets]).std(0).tolist(),
            "rmse": _rmse(fitted, self.targets),
        }
        if run is None:
            return metrics
        in_dim = int(self.x.shape[2])
        blob = _blob(cfg, self.loaded[1], self.model, in_dim, self.mean, self.std)
        files.write(run.file(FILE), blob)
        if cfg.val_data is not None:
            val = encode(run.file(FILE), cfg.val_data)
            metrics["val_rmse"] = _rmse(val, _targets(cfg, demo_states(cfg.val_data)))
        plot_fit(fitted, self.targets, _labels(cfg.data), run.file("fit.png"), cfg.target)
        run.log(f"fitted a temporal head ({cfg.target}) on {cfg.data}: rmse {metrics['rmse']}")
        return metrics


def _blob(cfg: TemporalConfig, encoder: dict, head, in_dim: int, mean, std) -> dict:
    """The temporal run's checkpoint: the head, its inputs' normalisation, and the frame
    encoder it reads (without that encoder's optimizer state)."""
    return {
        "format": FORMAT,
        "eil_version": __version__,
        "config": cfg.model_dump(mode="json"),
        "encoder": {
            k: v for k, v in encoder.items() if k not in ("optimizer", "generator", "path")
        },
        "in_dim": in_dim,
        "state_mean": torch.from_numpy(mean),
        "state_std": torch.from_numpy(std),
        "head": {k: v.detach().clone() for k, v in head.state_dict().items()},
        "data": {"path": str(cfg.data), "sha256": checksum(cfg.data)},
    }


def _labels(dataset: Path) -> list[np.ndarray | None]:
    with Dataset(dataset) as ds:
        return [ep.extraneous if ep.has("extraneous") else None for ep in ds]


def plot_fit(pred, targets, labels, out: Path, name: str, demos: int = 3) -> None:
    """The head's outputs (dashed) against the target (solid) for the first ``demos``
    demos, extraneous frames (where labelled) shaded red."""
    n = min(demos, len(pred))
    fig = Figure(figsize=(8, 2.2 * n))
    axes = fig.subplots(n, 1, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        target = targets[i].numpy()
        for d, part in enumerate(target_parts(name)):
            (line,) = ax.plot(target[:, d], lw=1.2, label=part)
            ax.plot(pred[i][:, d], ls="--", lw=1.0, color=line.get_color())
        if labels[i] is not None:
            for t in np.flatnonzero(labels[i]):
                ax.axvspan(t - 0.5, t + 0.5, color="red", alpha=0.12, lw=0)
        ax.set(ylabel=f"demo {i}")
    axes[0, 0].set_title(f"target {name} (solid) and the temporal head's output (dashed)")
    axes[0, 0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[-1, 0].set_xlabel("frame (red: extraneous)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)

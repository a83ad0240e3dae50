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
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from pydantic import Field

from eil import EilError, __version__
from eil import checkpoint as files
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
from eil.training import check_finite, plot_history


class TemporalConfig(Strict):
    encoder: Path  # the frame encoder's run folder or .pt
    data: Path  # the demos to fit the head on (those to be aligned)
    val_data: Path | None = None  # demos to score the fit on (RMSE only)
    target: TargetName = "contact"
    # what the GRU reads each frame: the frame embedding, the gripper state (position and
    # velocity, standardised), or both
    inputs: Literal["embedding", "embedding-state", "state"] = "embedding-state"
    hidden: int = Field(64, ge=1)
    steps: int = Field(1500, ge=1)
    batch_demos: int = Field(16, ge=1)
    lr: float = Field(3e-3, gt=0)
    contact_height_m: float = Field(0.035, gt=0)  # target contact: the table's height
    seed: int = 0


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
    on_step: Callable[[int, float], None] | None = None,
) -> dict:
    """Fit a temporal head on ``cfg.data`` into the run folder ``out``; returns metrics."""
    for path in (cfg.data, cfg.val_data):
        if path is not None and not Path(path).is_file():
            raise EilError(f"{path}: no such file")
    if is_temporal(cfg.encoder):
        raise EilError(f"{cfg.encoder}: is a temporal run; give the frame encoder it was fitted on")
    loaded = load_checked(cfg.encoder, cfg.data)  # errors before the run folder exists
    if cfg.val_data is not None:
        where = f"encoder {loaded[1]['path']}"
        task = (loaded[1].get("data") or {}).get("task")
        check_compatible(loaded[0].config, cfg.val_data, dataset_spec(cfg.val_data), where, task)
    states = demo_states(cfg.data)
    if len(states) < 2:
        raise EilError(f"{cfg.data}: needs at least 2 demos, got {len(states)}")
    with RunDir(out, force=force, inputs=(cfg.encoder, cfg.data, cfg.val_data)) as run:
        metrics = _fit(cfg, run, loaded, states, on_step)
        run.mark_complete()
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


def _fit(cfg: TemporalConfig, run: RunDir, loaded, states, on_step) -> dict:
    run.write_json("config.json", cfg.model_dump(mode="json"))
    embs = encode(cfg.encoder, cfg.data, loaded=loaded)
    allstates = np.concatenate(states)
    mean, std = allstates.mean(0), np.maximum(allstates.std(0), 1e-6)
    seqs = head_inputs(cfg.inputs, embs, states, mean, std)
    targets = _targets(cfg, states)
    # padding comes after each demo's last frame, and the GRU is causal: it never reaches
    # the output of a real frame (and the loss leaves padded frames out)
    x, valid = _padded(seqs)
    y, _ = _padded(targets)

    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    head = TemporalHead(x.shape[2], cfg.hidden, target_width(cfg.target))
    opt = torch.optim.Adam(head.parameters(), lr=cfg.lr)
    history: dict = {"loss": []}
    t0 = time.perf_counter()
    for step in range(1, cfg.steps + 1):
        idx = torch.randperm(len(seqs), generator=gen)[: cfg.batch_demos]
        m = valid[idx]
        sq = ((head(x[idx]) - y[idx]) ** 2).sum(-1)
        loss = (sq * m).sum() / m.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
        value = check_finite(loss.item(), step, "temporal head training")
        history["loss"].append([step, value])
        if on_step is not None:
            on_step(step, value)
    seconds = time.perf_counter() - t0

    fitted = apply_head(head, seqs)
    metrics = {
        "steps": cfg.steps,
        "train_seconds": seconds,
        "final_loss": history["loss"][-1][1],
        "demos": len(seqs),
        "target_std": np.concatenate([t.numpy() for t in targets]).std(0).tolist(),
        "rmse": _rmse(fitted, targets),
    }
    files.write(run.file(FILE), _blob(cfg, loaded[1], head, int(x.shape[2]), mean, std))
    if cfg.val_data is not None:
        val = encode(run.file(FILE), cfg.val_data)
        metrics["val_rmse"] = _rmse(val, _targets(cfg, demo_states(cfg.val_data)))
    run.write_json("metrics.json", metrics)
    run.write_json("history.json", history)
    plot_history(history, run.file("loss.png"), {})
    plot_fit(fitted, targets, _labels(cfg.data), run.file("fit.png"), cfg.target)
    run.log(f"fitted a temporal head ({cfg.target}) on {cfg.data}: rmse {metrics['rmse']}")
    return metrics


def _labels(dataset: Path) -> list[np.ndarray | None]:
    with Dataset(dataset) as ds:
        return [ep.extraneous if ep.has("extraneous") else None for ep in ds]


def plot_fit(pred, targets, labels, out: Path, name: str, demos: int = 3) -> None:
    """The head's outputs (dashed) against the target (solid) for the first ``demos``
    demos, extraneous frames (where labelled) shaded red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(demos, len(pred))
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n), squeeze=False)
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
    plt.close(fig)

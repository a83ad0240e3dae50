"""`eil embed train` and `eil embed encode`: frame embeddings."""

from __future__ import annotations

from pathlib import Path

import typer

from eil import EilError
from eil.choices import (
    ActionNorm,
    AuxName,
    AuxReadout,
    AuxTarget,
    Backbone,
    Device,
    EmbedLoss,
    EncoderInputs,
    TemporalInputs,
)
from eil.cli import LazyBar, app, given_options, refuse_unused
from eil.config import validate_options

embed_app = typer.Typer(no_args_is_help=True, help="Learn and apply frame embeddings.")
app.add_typer(embed_app, name="embed")


@embed_app.command("train")
def embed_train(
    ctx: typer.Context,
    data: Path = typer.Option(..., "--data", help="training dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help="run folder"),
    val_data: Path = typer.Option(None, help="validation dataset (e.g. perfect demos)"),
    val_demos: int = typer.Option(4, help="demos held out of --data without --val-data"),
    inputs: EncoderInputs = typer.Option("image-action"),
    action_norm: ActionNorm = typer.Option(
        "step", help="psi_A's continuous input: unit (direction) or step (length kept)"
    ),
    loss: EmbedLoss = typer.Option("tcc"),
    backbone: Backbone = typer.Option("conv", help="conv: fast on CPU"),
    backbone_weights: Path = typer.Option(None, help="local ResNet-18 state dict"),
    embed_dim: int = typer.Option(32, help="embedding width D"),
    steps: int = typer.Option(1500),
    batch_videos: int = typer.Option(8),
    frames: int = typer.Option(32, help="frames sampled per video each step"),
    lr: float = typer.Option(1e-3),
    temperature: float = typer.Option(0.1, help="TCC softmax temperature"),
    augment: bool = typer.Option(False, help="crop and recolour each training video"),
    aux: AuxTarget = typer.Option(
        "none",
        help="self-supervised auxiliary (see eil/embed/targets.py)",
    ),
    aux_weight: float = typer.Option(1.0, help="weight of --aux"),
    aux_readout: AuxReadout = typer.Option(
        "linear",
        help="linear: a learned head; embedding: its first dimensions",
    ),
    contact_height_m: float = typer.Option(
        0.035, "--contact-height", help="--aux contact: the gripper is at the table below this (m)"
    ),
    seed: int = typer.Option(0),
    device: Device = typer.Option("auto"),
    force: bool = typer.Option(False, "--force"),
    resume: bool = typer.Option(False, "--resume"),
) -> None:
    """Train an encoder with TCC (or the TCN baseline) and report alignment metrics."""
    from eil.stages.embed import EmbedTrainConfig, train

    no_aux = "without --aux" if aux == "none" else None
    refuse_unused(
        ctx,
        aux_weight=no_aux,
        aux_readout=no_aux,
        contact_height_m=None if aux == "contact" else "without --aux contact",
        temperature=None if loss == "tcc" else "to --loss tcn",
        action_norm=None if inputs != "image" else "with --inputs image (no action input)",
        val_demos=None if val_data is None else "with --val-data (no demos are held out)",
    )
    cfg = validate_options(EmbedTrainConfig, locals(), "embed train options")
    for path in (cfg.data, cfg.val_data):
        if path is not None and not path.is_file():
            raise EilError(f"{path}: no such file")
    with LazyBar(total=cfg.steps, unit="step", desc=f"embed {cfg.loss}") as bar:

        def step(i: int, value: float) -> None:
            bar.update_to(i, loss=f"{value:.4f}")

        metrics = train(
            cfg, out, force=force, resume=resume, on_step=step, given=given_options(ctx)
        )
    _print_encoder(out, metrics)


def _print_encoder(out: Path, metrics: dict) -> None:
    val = metrics.get("val", {})
    print(
        f"encoder: {out}/encoder.pt  steps {metrics['steps']}  "
        f"{metrics['train_seconds']:.0f} s  ({metrics['frames_per_s']:.0f} frames/s)"
    )
    if "kendall_tau" in val:
        print(
            f"held-out demos: cycle-consistency {val['cycle_consistency']:.3f}  "
            f"Kendall's tau {val['kendall_tau']:.3f}"
        )


@embed_app.command("temporal")
def embed_temporal(
    ctx: typer.Context,
    encoder: Path = typer.Option(..., "--encoder", help="frame encoder run (eil embed train)"),
    data: Path = typer.Option(..., "--data", help="demos to fit on: those to align (.h5)"),
    out: Path = typer.Option(..., "--out", help="run folder"),
    val_data: Path = typer.Option(None, help="demos to score the fit on (.h5)"),
    target: AuxName = typer.Option("contact", help="what the head is fitted to"),
    inputs: TemporalInputs = typer.Option("embedding-state"),
    hidden: int = typer.Option(64, help="GRU width"),
    steps: int = typer.Option(1500),
    lr: float = typer.Option(3e-3),
    contact_height: float = typer.Option(0.035, help="target contact: table height (m)"),
    seed: int = typer.Option(0),
    force: bool = typer.Option(False, "--force"),
    resume: bool = typer.Option(False, "--resume"),
) -> None:
    """Fit a causal GRU over a frame encoder's embeddings to a self-supervised target; the
    run is an encoder for eil embed encode / eil align --encoder."""
    from eil.stages.embed import TemporalConfig, train_temporal

    cfg = validate_options(
        TemporalConfig, locals(), "embed temporal options", contact_height_m=contact_height
    )
    with LazyBar(total=cfg.steps, unit="step", desc=f"temporal {cfg.target}") as bar:
        m = train_temporal(
            cfg,
            out,
            force=force,
            resume=resume,
            on_step=lambda i, v: bar.update_to(i, loss=f"{v:.4f}"),
            given=given_options(ctx),
        )
    rmse = " ".join(f"{v:.3f}" for v in m["rmse"])
    spread = " ".join(f"{v:.3f}" for v in m["target_std"])
    print(f"temporal head: {out}/temporal.pt  {m['train_seconds']:.0f} s  rmse {rmse}")
    print(f"target spread (std) {spread}")
    if "val_rmse" in m:
        print("held-out rmse " + " ".join(f"{v:.3f}" for v in m["val_rmse"]))


@embed_app.command("encode")
def embed_encode(
    encoder: Path = typer.Option(..., "--encoder", help="encoder or temporal run, or its .pt"),
    data: Path = typer.Option(..., "--data", help="dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help="embeddings (.npz)"),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Embed every frame of a dataset: one (T_i, D) array per demo."""
    from eil.stages.embed import encode_dataset

    with LazyBar(unit="demo", desc="encode") as bar:

        def on_demo(i: int, n: int) -> None:
            bar.kw["total"] = n  # the bar appears on the first demo, after every check
            bar.update(1)

        embs = encode_dataset(encoder, data, out, force=force, on_demo=on_demo)
    print(f"wrote {out}: {len(embs)} demos, D = {embs[0].shape[1]}")

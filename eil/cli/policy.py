"""`eil train` and `eil eval`: behaviour cloning and its evaluation."""

from __future__ import annotations

from pathlib import Path

import typer

from eil import EilError
from eil.choices import (
    ActionKind,
    Backbone,
    ChunkUse,
    Device,
    PolicyLoss,
    PolicyOptimizer,
    Runtime,
)
from eil.cli import LazyBar, app, given_options, refuse_unused
from eil.config import validate_options


@app.command()
def train(
    ctx: typer.Context,
    data: Path = typer.Option(..., "--data", help="dataset (.h5) to imitate"),
    out: Path = typer.Option(..., "--out", help="run folder"),
    selection: Path = typer.Option(None, help="selection.npz: train on the kept frames (EIL)"),
    use_state: bool = typer.Option(False, "--use-state", help="also feed gripper pos/vel"),
    state_velocity: bool = typer.Option(
        True, "--state-velocity/--no-state-velocity", help="with --use-state: velocity too"
    ),
    backbone: Backbone = typer.Option("resnet18", help="resnet18: the paper's; conv: quick"),
    backbone_weights: Path = typer.Option(None, help="local ResNet-18 state dict"),
    epochs: int = typer.Option(20),
    steps: int = typer.Option(None, help="total optimizer steps (overrides --epochs)"),
    batch_size: int = typer.Option(32),
    lr: float = typer.Option(3e-4),
    optimizer: PolicyOptimizer = typer.Option(
        "adamw-cosine", help="adam: constant rate, as the paper's released code"
    ),
    loss: PolicyLoss = typer.Option("l2", help="continuous actions; l2: the paper's"),
    val_demos: int = typer.Option(4, help="demos held out for validation"),
    augment: bool = typer.Option(True, "--augment/--no-augment", help="crop + colour jitter"),
    crop_scale: float = typer.Option(0.8, help="smallest crop side, a fraction of the image"),
    mirror: bool = typer.Option(
        False, "--mirror/--no-mirror", help="also mirrored frames (a mirror-symmetric task)"
    ),
    chunk: int = typer.Option(1, help="actions learned per frame, ensembled over time (ACT)"),
    seed: int = typer.Option(0),
    device: Device = typer.Option("auto"),
    force: bool = typer.Option(False, "--force"),
    resume: bool = typer.Option(False, "--resume"),
) -> None:
    """Behaviour cloning: all frames (BC), a selection (EIL) or perfect demos (Oracle)."""

    from eil.stages.train import BCTrainConfig, train_policy

    refuse_unused(
        ctx,
        state_velocity=None if use_state else "without --use-state",
        epochs=None if steps is None else "with --steps (which sets the length)",
        crop_scale=None if augment else "with --no-augment",
    )
    cfg = validate_options(BCTrainConfig, locals(), "train options")
    with LazyBar(unit="batch", desc="train") as bar:

        def on_batch(epoch, b, loss):
            bar.update(1, epoch=epoch + 1, loss=f"{loss:.4f}")

        m = train_policy(
            cfg, out, force=force, resume=resume, on_batch=on_batch, given=given_options(ctx)
        )
    final = m["final"]
    print(
        f"trained {m['epochs']} epochs on {m['train_frames']} frames in {m['train_seconds']:.0f} s"
        f" ({m['images_per_s']:.0f} images/s); val {final}; wrote {out}/best.pt, last.pt"
    )


@app.command("eval")
def eval_(
    ctx: typer.Context,
    out: Path = typer.Option(..., "--out", help="run folder"),
    robot: str = typer.Option("sim", help="evaluation runs on the sim"),
    task: str = typer.Option("reach"),
    policy: str = typer.Option(..., help="policy run folder or .pt, or 'random'"),
    episodes: int = typer.Option(50),
    seeds: int = typer.Option(3),
    videos: int = typer.Option(0, help="rollout videos to write (seed 0)"),
    action_space: ActionKind = typer.Option(None, help="for --policy random"),
    image_size: int = typer.Option(84, help="for --policy random"),
    runtime: Runtime = typer.Option("auto", help="policy inference"),
    chunks: ChunkUse = typer.Option(
        "ensemble", help="a chunked policy: ACT's ensemble, or each chunk's first action"
    ),
    allow_incomplete: bool = typer.Option(
        False, "--allow-incomplete", help="a policy whose training did not finish: warn only"
    ),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Success rate and minimum distance over seeds x episodes on the sim."""

    from eil.stages.evaluate import EvalConfig, evaluate, format_results

    if robot != "sim":
        raise EilError(f"eil eval runs on --robot sim (use eil deploy for {robot!r})")
    trained = None if policy == "random" else "to a trained policy (it knows its own)"
    refuse_unused(ctx, action_space=trained, image_size=trained)
    if policy == "random" and action_space is None:
        action_space = "continuous"
    cfg = validate_options(
        EvalConfig,
        locals(),
        "eval options",
        action_space=action_space if policy == "random" else None,
    )
    with LazyBar(total=episodes * seeds, unit="ep", desc=f"eval {task}") as bar:
        report = evaluate(cfg, out, force=force, on_episode=lambda i: bar.update(1))
    print(format_results({policy: report}))

"""`eil deploy`: a policy on a robot."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from eil.choices import CameraName, ChunkUse, Runtime
from eil.cli import LazyBar, app, refuse_unused
from eil.config import validate_options


@app.command()
def deploy(
    ctx: typer.Context,
    out: Path = typer.Option(..., "--out", help="run folder: steps.jsonl, sent.jsonl, report"),
    robot: str = typer.Option("sim", help="sim or franka"),
    policy: str = typer.Option(..., help="policy run folder or .pt, or 'random'"),
    host: str = typer.Option("172.16.0.2", help="Franka controller IP (--robot franka)"),
    camera: CameraName = typer.Option(None, help="franka; default realsense"),
    camera_serial: str = typer.Option(None, help="RealSense serial (default: the first)"),
    task: str = typer.Option(None, help="scene for sim / sim camera (default: the policy's)"),
    max_steps: int = typer.Option(None, help="default 1.2 x the task's demo length"),
    episodes: int = typer.Option(1, help="trials, from scene seeds --seed, --seed + 1, ..."),
    dry_run: bool = typer.Option(False, "--dry-run", help="compute and log, never move"),
    dynamics_factor: float = typer.Option(0.1, help="fraction of the arm's limits"),
    action_space: str = typer.Option(None, help="for --policy random"),
    seed: int = typer.Option(0),
    runtime: Runtime = typer.Option("auto", help="policy inference"),
    chunks: ChunkUse = typer.Option(
        "ensemble", help="a chunked policy: ACT's ensemble, or each chunk's first action"
    ),
    handshake_timeout_s: float = typer.Option(
        5.0, "--handshake-timeout", help="s to wait for the controller's libfranka reply"
    ),
    allow_incomplete: bool = typer.Option(
        False, "--allow-incomplete", help="a policy whose training did not finish: warn only"
    ),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Run a policy on the sim or the real arm through the evaluation control loop."""
    from eil.stages.deploy import DeployConfig
    from eil.stages.deploy import deploy as run_deploy

    franka = None if robot == "franka" else "to --robot sim"
    refuse_unused(
        ctx,
        action_space=None if policy == "random" else "to a trained policy (it knows its own)",
        host=franka,
        camera_serial=franka,
        handshake_timeout_s=franka,
        dynamics_factor=franka,
    )
    cfg = validate_options(DeployConfig, locals(), "deploy options")
    before = _ask_for_scene(cfg.episodes) if cfg.real_scene and cfg.episodes > 1 else None
    with LazyBar(unit="step", desc=f"deploy {robot}") as bar:
        report = run_deploy(
            cfg, out, force=force, on_step=lambda n: bar.update(1), before_episode=before
        )
    shown = {k: v for k, v in report.items() if k not in ("metrics", "trials")}
    print(json.dumps(shown))
    if "metrics" in report:
        print("task metrics:", json.dumps(report["metrics"]))
    elif "success_rate" in report:
        wins = sum(t["metrics"]["success"] for t in report["trials"])
        print(f"success: {wins} of {len(report['trials'])} trials")


def _ask_for_scene(episodes: int):
    def ask(k: int) -> None:
        if k > 0:
            typer.prompt(
                f"trial {k + 1} of {episodes}: set the scene up, then press Enter",
                default="",
                show_default=False,
                err=True,
            )

    return ask

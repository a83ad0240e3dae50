"""`eil collect`, `eil info`, `eil video`, `eil export`: datasets."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from eil import EilError
from eil.choices import ActionKind, CameraName, ExportFormat, Render, TaskName, TeleopName
from eil.cli import LazyBar, app


@app.command()
def collect(
    out: Path = typer.Option(..., "--out", help="HDF5 file to write"),
    robot: str = typer.Option("sim", help="robot backend"),
    task: TaskName = typer.Option("reach"),
    episodes: int = typer.Option(40, help="number of demonstrations"),
    perfect: bool = typer.Option(False, "--perfect", help="no extraneous segments"),
    action_space: ActionKind = typer.Option("continuous"),
    step_m: float = typer.Option(None, help="action step in metres (default: the task's)"),
    image_size: int = typer.Option(84, help="square image size in pixels"),
    render: Render = typer.Option("fast", help="fast: collision meshes; visual: full meshes"),
    workers: int = typer.Option(1, help="collection processes"),
    seed: int = typer.Option(0, help="base seed; episode i depends on (seed, i) only"),
    task_config: Path = typer.Option(None, help="task YAML (default configs/tasks/TASK.yaml)"),
    force: bool = typer.Option(False, "--force", help="overwrite an existing --out"),
    teleop: TeleopName = typer.Option(
        None, help="replay: keys from --teleop-file; script: the scripted discrete expert's keys"
    ),
    teleop_file: Path = typer.Option(None, help="keys to replay (see eil/hw/teleop.py)"),
    host: str = typer.Option("172.16.0.2", help="Franka controller IP (--robot franka)"),
    camera: CameraName = typer.Option("realsense", help="with --robot franka"),
) -> None:
    """Collect demonstrations: scripted on the sim (with labelled extraneous segments), or
    teleoperated (--teleop) on the Franka or the sim with the six discrete moves."""
    from eil.stages.collect import check_robot, make_config
    from eil.stages.collect import collect as run_collect
    from eil.stages.info import check_writable, dataset_info

    check_robot(robot)
    if teleop is not None:
        arm = dict(robot=robot, task=task, image_size=image_size, host=host, camera=camera)
        _collect_teleop(
            out,
            teleop,
            teleop_file,
            arm=arm,
            episodes=episodes,
            seed=seed,
            perfect=perfect,
            force=force,
        )
        return
    if robot != "sim":
        raise EilError(f"scripted collection needs --robot sim (got {robot!r}); or use --teleop")
    if episodes < 1:
        raise EilError(f"--episodes must be at least 1, got {episodes}")
    if workers < 1:
        raise EilError(f"--workers must be at least 1, got {workers}")
    check_writable(out, force)
    config = make_config(
        task,
        task_config,
        episodes=episodes,
        perfect=perfect,
        action_space=action_space,
        step_m=step_m,
        image_size=image_size,
        render=render,
        seed=seed,
    )
    with LazyBar(total=episodes, unit="ep", desc=f"collect {task}") as bar:
        run_collect(config, out, workers=workers, force=force, progress=lambda ep: bar.update(1))
    _print_summary(dataset_info(out))


def _collect_teleop(
    out: Path,
    teleop: str,
    teleop_file: Path | None,
    *,
    arm: dict,
    episodes: int,
    seed: int,
    perfect: bool,
    force: bool,
) -> None:
    """``eil collect --teleop``: ``arm``, teleop_robot's arguments; ``episodes``, the most a
    person records (a scripted operator's count)."""
    from eil.stages.info import check_writable, dataset_info
    from eil.stages.teleop import (
        ScriptedOperator,
        TeleopPolicy,
        collect_teleop,
        keyboard_keys,
        replay_keys,
        teleop_robot,
    )

    check_writable(out, force)
    if teleop_file is not None and teleop != "replay":
        raise EilError("--teleop-file goes with --teleop replay")
    keys = None
    if teleop == "replay":
        if teleop_file is None:
            raise EilError("--teleop replay needs --teleop-file FILE")
        keys = replay_keys(teleop_file)
    elif teleop == "keyboard":
        keys = keyboard_keys()
    elif teleop != "script":
        raise EilError(f"--teleop must be keyboard, replay or script, got {teleop!r}")
    robot = teleop_robot(**arm)
    if keys is None:
        driver = ScriptedOperator(robot, episodes, seed, perfect)
    else:
        driver = TeleopPolicy(keys, perfect)
    with LazyBar(unit="ep", desc="teleop") as bar:
        collect_teleop(
            robot,
            driver,
            out,
            arm["task"],
            max_episodes=episodes,
            force=force,
            on_episode=lambda n: bar.update(1),
        )
    _print_summary(dataset_info(out))


def _print_summary(s: dict) -> None:
    rows = [
        ("file", s["path"]),
        ("task", s["task"]),
        ("episodes", s["episodes"]),
        ("frames", f"{s['frames']} ({s['length_min']}-{s['length_max']} per episode)"),
        ("extraneous", f"{s['extraneous_frames']} frames, {100 * s['extraneous_share']:.1f} %"),
        ("expert success", f"{100 * s['expert_success']:.1f} %"),
        ("action space", f"{s['action_space']} (step {s['step_m']} m)"),
        ("image size", f"{s['image_size']}x{s['image_size']}"),
    ]
    for k, v in rows:
        print(f"{k:>15}: {v}")


@app.command()
def info(
    path: Path = typer.Argument(..., help="dataset (.h5)"),
    selection: Path = typer.Option(None, help="a selection.npz of this dataset: score it"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Summarise a dataset: episodes, frames, extraneous share, expert success, spaces;
    with --selection, that selection's label-free quality and how well it removes the
    labelled extraneous frames.
    A dataset that breaks the format is not summarised: every problem is listed (exit 2)."""
    from eil.stages.info import dataset_info, dataset_problems, selection_table

    problems = dataset_problems(path)
    if problems:
        if as_json:
            print(json.dumps({"path": str(path), "problems": problems}))
        for problem in problems:
            typer.echo(f"error: {problem}", err=True)
        raise typer.Exit(2)
    s = dataset_info(path, selection)
    if as_json:
        print(json.dumps(s))
        return
    _print_summary(s)
    if selection is not None:
        print()
        print(selection_table(selection.parent.name or str(selection), s))


@app.command()
def video(
    path: Path = typer.Argument(..., help="dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help=".mp4/.gif video or .png contact sheet"),
    episode: int = typer.Option(0, help="episode index"),
    fps: int = typer.Option(10),
    selection: Path = typer.Option(None, help="a selection.npz of it: wash out what it dropped"),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Write an episode's frames, extraneous ones framed in red (and with --selection the
    dropped ones washed out)."""
    from eil.stages.info import video as write_video

    write_video(path, episode, out, fps=fps, force=force, selection=selection)
    print(f"wrote {out}")


@app.command()
def export(
    data: Path = typer.Option(..., "--data", help="eil dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help="robomimic: a .hdf5 file; lerobot: a folder"),
    fmt: ExportFormat = typer.Option("robomimic", "--format", help="the layout to write"),
    selection: Path = typer.Option(None, help="selection.npz of --data: its kept frames only"),
    all_frames: bool = typer.Option(
        False, "--all-frames", help="with --selection: every frame, and its extraneous_pred"
    ),
    force: bool = typer.Option(False, "--force", help="replace an earlier export at --out"),
) -> None:
    """Export a dataset (cleaned by a selection, or whole) in robomimic's HDF5 layout
    (data/demo_i/{obs/*, actions, rewards, dones}, units in the attributes) or as a
    LeRobotDataset (with the lerobot extra)."""
    from eil.stages.export import export as run_export

    written = run_export(data, out, selection, fmt=fmt, all_frames=all_frames, force=force)
    skipped = written["demos_left_out"]
    note = f"; demos with no kept frame left out: {skipped}" if skipped else ""
    print(f"{out}: {fmt}, {written['demos']} demos, {written['frames']} frames{note}")

"""The ``eil`` command: one subcommand per pipeline step.

Errors the user can act on (``EilError``) print as one line on stderr with exit code 2;
Ctrl-C exits with 130 after cleaning up.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from eil import EilError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Extraneousness-Aware Imitation Learning (EIL).",
)


@app.command()
def collect(
    out: Path = typer.Option(..., "--out", help="HDF5 file to write"),
    robot: str = typer.Option("sim", help="robot backend"),
    task: str = typer.Option("reach", help="reach, push or stir"),
    episodes: int = typer.Option(40, help="number of demonstrations"),
    perfect: bool = typer.Option(False, "--perfect", help="no extraneous segments"),
    action_space: str = typer.Option("continuous", help="continuous or discrete"),
    step_m: float = typer.Option(None, help="action step in metres (default: the task's)"),
    image_size: int = typer.Option(84, help="square image size in pixels"),
    render: str = typer.Option("fast", help="fast (collision meshes) or visual (full meshes)"),
    workers: int = typer.Option(1, help="collection processes"),
    seed: int = typer.Option(0, help="base seed; episode i depends on (seed, i) only"),
    task_config: Path = typer.Option(None, help="task YAML (default configs/tasks/TASK.yaml)"),
    force: bool = typer.Option(False, "--force", help="overwrite an existing --out"),
) -> None:
    """Collect scripted demonstrations (with labelled extraneous segments) into a dataset."""
    from tqdm import tqdm

    from eil.data.collect import collect as run_collect
    from eil.data.collect import make_config
    from eil.data.dataset import Dataset, check_writable
    from eil.robots.registry import available_robots

    if robot not in available_robots():
        raise EilError(f"unknown robot {robot!r} (available: {', '.join(available_robots())})")
    if robot != "sim":
        raise EilError(f"scripted collection needs --robot sim (got {robot!r})")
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
    with tqdm(total=episodes, unit="ep", desc=f"collect {task}", file=sys.stderr) as bar:
        run_collect(config, out, workers=workers, force=force, progress=lambda ep: bar.update(1))
    with Dataset(out) as ds:
        _print_summary(ds.summary())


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
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Summarise a dataset: episodes, frames, extraneous share, expert success, spaces."""
    from eil.data.dataset import Dataset

    with Dataset(path) as ds:
        s = ds.summary()
    if as_json:
        print(json.dumps(s))
    else:
        _print_summary(s)


@app.command()
def video(
    path: Path = typer.Argument(..., help="dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help=".mp4/.gif video or .png contact sheet"),
    episode: int = typer.Option(0, help="episode index"),
    fps: int = typer.Option(10),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Write an episode's frames, extraneous ones framed in red."""
    from eil.data.dataset import Dataset, check_writable
    from eil.data.video import write_episode_video

    check_writable(out, force)
    if out.suffix.lower() not in (".mp4", ".gif", ".png"):
        raise EilError(f"{out}: output must end in .mp4, .gif or .png")
    with Dataset(path) as ds:
        ep = ds[episode]
        write_episode_video(ep.rgb[()], ep.extraneous, out, fps=fps)
    print(f"wrote {out}")


def main() -> None:
    try:
        # non-standalone: typer returns an exit code (130 after Ctrl-C) instead of exiting
        code = app(standalone_mode=False)
        if isinstance(code, int) and code != 0:
            if code == 130:
                print("interrupted; unfinished outputs were removed", file=sys.stderr)
            sys.exit(code)
    except EilError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except (KeyboardInterrupt, typer.Abort):
        print("interrupted; unfinished outputs were removed", file=sys.stderr)
        sys.exit(130)
    except typer.Exit as err:
        sys.exit(err.exit_code)
    except typer.TyperException as err:  # usage errors: bad or missing options
        print(f"error: {err.format_message()}", file=sys.stderr)
        sys.exit(err.exit_code)
    except OSError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()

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
    teleop: str = typer.Option(None, help="keyboard, or replay (with --teleop-file)"),
    teleop_file: Path = typer.Option(None, help="keys to replay (see eil/hw/teleop.py)"),
    host: str = typer.Option("172.16.0.2", help="Franka controller IP (--robot franka)"),
    camera: str = typer.Option("realsense", help="realsense or sim (--robot franka)"),
) -> None:
    """Collect demonstrations: scripted on the sim (with labelled extraneous segments), or
    teleoperated (--teleop) on the Franka or the sim with the six discrete moves."""
    from tqdm import tqdm

    from eil.data.collect import collect as run_collect
    from eil.data.collect import make_config
    from eil.data.dataset import Dataset, check_writable
    from eil.robots.registry import available_robots

    if robot not in available_robots():
        raise EilError(f"unknown robot {robot!r} (available: {', '.join(available_robots())})")
    if teleop is not None:
        _collect_teleop(
            out, robot, task, episodes, teleop, teleop_file, host, camera, image_size, force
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
    with tqdm(total=episodes, unit="ep", desc=f"collect {task}", file=sys.stderr) as bar:
        run_collect(config, out, workers=workers, force=force, progress=lambda ep: bar.update(1))
    with Dataset(out) as ds:
        _print_summary(ds.summary())


class _LazyBar:
    """A tqdm bar that appears on its first update, so that input errors, found before any
    work starts, print alone."""

    def __init__(self, **kw):
        self.kw, self.bar = kw, None

    def update(self, n: int = 1, **postfix) -> None:
        from tqdm import tqdm

        if self.bar is None:
            self.bar = tqdm(file=sys.stderr, **self.kw)
        if postfix:
            self.bar.set_postfix(refresh=False, **postfix)
        self.bar.update(n)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.close()


def _collect_teleop(out, robot, task, episodes, teleop, teleop_file, host, camera, size, force):
    from eil.config import load_task_config
    from eil.data.dataset import Dataset, check_writable
    from eil.hw.teleop import collect_teleop, keyboard_keys, replay_keys
    from eil.robots.actions import ActionSpace
    from eil.robots.registry import make_robot

    check_writable(out, force)
    if teleop == "replay":
        if teleop_file is None:
            raise EilError("--teleop replay needs --teleop-file FILE")
        keys = replay_keys(teleop_file)
    elif teleop == "keyboard":
        keys = keyboard_keys()
    else:
        raise EilError(f"--teleop must be keyboard or replay, got {teleop!r}")
    space = ActionSpace("discrete", load_task_config(task).step_m["discrete"])
    if robot == "sim":
        arm = make_robot("sim", task=task, action_space=space, image_size=size)
    elif robot == "franka":
        from eil.hw.camera import make_camera

        cam = make_camera(camera, task, size)
        arm = make_robot("franka", host=host, camera=cam, action_space=space, image_size=size)
    else:
        raise EilError(f"unknown robot {robot!r} (sim or franka)")
    with _LazyBar(unit="ep", desc="teleop") as bar:
        collect_teleop(
            arm,
            keys,
            out,
            task,
            max_episodes=episodes,
            force=force,
            on_episode=lambda n: bar.update(1),
        )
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
    selection: Path = typer.Option(None, help="a selection.npz of this dataset: score it"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Summarise a dataset: episodes, frames, extraneous share, expert success, spaces;
    with --selection, how well that selection removes the labelled extraneous frames."""
    from eil.data.dataset import Dataset

    with Dataset(path) as ds:
        s = ds.summary()
        labels = [ds[i].extraneous if ds[i].has("extraneous") else None for i in range(len(ds))]
    if selection is not None:
        from eil.align.files import load_selection
        from eil.align.metrics import format_table, selection_metrics

        if any(lab is None for lab in labels):
            raise EilError(f"{path}: has no extraneous labels to score --selection against")
        s["selection"] = selection_metrics(load_selection(selection, path), labels)
    if as_json:
        print(json.dumps(s))
        return
    _print_summary(s)
    if selection is not None:
        print()
        print(format_table({selection.parent.name or str(selection): s["selection"]["overall"]}))


@app.command()
def align(
    data: Path = typer.Option(..., "--data", help="dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help="run folder"),
    method: str = typer.Option("uva", help="uva (no reference), nn or dtw (with --reference)"),
    embeddings: Path = typer.Option(None, help="embeddings of --data (.npz, eil embed encode)"),
    encoder: Path = typer.Option(None, help="encoder run: embed --data (and a .h5 reference)"),
    reference: Path = typer.Option(None, help="perfect reference demos (.h5 or .npz)"),
    reference_episode: int = typer.Option(0, help="which demo of --reference"),
    reference_stat: str = typer.Option("mean", help="UVA: mean or median virtual reference"),
    lookahead: int = typer.Option(None, help="UVA: frames selection may look ahead (all)"),
    stop_ratio: float = typer.Option(3.0, help="UVA: end a walk this far off (<=0: never)"),
    gap_ratio: float = typer.Option(0.5, help="UVA: keep skipped frames this near the way"),
    max_voters: int = typer.Option(64, help="UVA: demos proposing each round (<=0: all)"),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Keep the frames the demos agree on, drop the extraneous ones (selection.npz)."""
    from eil.align.stage import align as run_align
    from eil.align.stage import report_table

    options = {
        "reference": reference_stat,
        "lookahead": lookahead,
        "stop_ratio": stop_ratio if stop_ratio > 0 else None,
        "gap_ratio": gap_ratio,
        "max_voters": max_voters if max_voters > 0 else None,
    }
    report = run_align(
        data,
        out,
        method,
        embeddings=embeddings,
        encoder=encoder,
        reference=reference,
        reference_episode=reference_episode,
        force=force,
        options=options if method == "uva" else None,
    )
    print(report_table(report))
    print(f"wrote {out}/selection.npz, report.json, alignment.png")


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


embed_app = typer.Typer(no_args_is_help=True, help="Learn and apply frame embeddings.")
app.add_typer(embed_app, name="embed")


@embed_app.command("train")
def embed_train(
    data: Path = typer.Option(..., "--data", help="training dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help="run folder"),
    val_data: Path = typer.Option(None, help="validation dataset (e.g. perfect demos)"),
    val_demos: int = typer.Option(4, help="demos held out of --data without --val-data"),
    inputs: str = typer.Option("image-action", help="image | image-action | image-action-state"),
    loss: str = typer.Option("tcc", help="tcc or tcn"),
    backbone: str = typer.Option("conv", help="conv (fast on CPU) or resnet18"),
    backbone_weights: Path = typer.Option(None, help="local ResNet-18 state dict"),
    embed_dim: int = typer.Option(32, help="embedding width D"),
    steps: int = typer.Option(1500),
    batch_videos: int = typer.Option(4),
    frames: int = typer.Option(20, help="frames sampled per video each step"),
    lr: float = typer.Option(3e-4),
    temperature: float = typer.Option(0.1, help="TCC softmax temperature"),
    aux: str = typer.Option(
        "none",
        help="self-supervised auxiliary: none, progress, hindsight, hindsight-next, remaining",
    ),
    aux_weight: float = typer.Option(1.0, help="weight of --aux"),
    aux_readout: str = typer.Option(
        "linear", help="linear (a learned head) or embedding (its first dimensions)"
    ),
    seed: int = typer.Option(0),
    device: str = typer.Option("auto", help="auto, cpu or cuda"),
    force: bool = typer.Option(False, "--force"),
    resume: bool = typer.Option(False, "--resume"),
) -> None:
    """Train an encoder with TCC (or the TCN baseline) and report alignment metrics."""
    from tqdm import tqdm

    from eil.config import validate_options
    from eil.embed.train import EmbedTrainConfig, train

    cfg = validate_options(EmbedTrainConfig, locals(), "embed train options")
    for path in (cfg.data, cfg.val_data):
        if path is not None and not path.is_file():
            raise EilError(f"{path}: no such file")
    with tqdm(total=cfg.steps, unit="step", desc=f"embed {cfg.loss}", file=sys.stderr) as bar:

        def step(i: int, value: float) -> None:
            bar.n = i
            bar.set_postfix(loss=f"{value:.4f}", refresh=False)
            bar.refresh()

        metrics = train(cfg, out, force=force, resume=resume, on_step=step)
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


@embed_app.command("encode")
def embed_encode(
    encoder: Path = typer.Option(..., "--encoder", help="encoder run folder or .pt file"),
    data: Path = typer.Option(..., "--data", help="dataset (.h5)"),
    out: Path = typer.Option(..., "--out", help="embeddings (.npz)"),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Embed every frame of a dataset: one (T_i, D) array per demo."""
    from tqdm import tqdm

    from eil.data.dataset import Dataset, check_writable
    from eil.embed.encode import encode, load_checked, save_embeddings

    check_writable(out, force)
    with Dataset(data) as ds:
        n = len(ds)
    loaded = load_checked(encoder, data)  # errors come before the progress bar
    with tqdm(total=n, unit="demo", desc="encode", file=sys.stderr) as bar:
        embs = encode(encoder, data, on_demo=lambda i: bar.update(1), loaded=loaded)
    save_embeddings(out, embs, data, str(encoder))
    print(f"wrote {out}: {len(embs)} demos, D = {embs[0].shape[1]}")


@app.command()
def train(
    data: Path = typer.Option(..., "--data", help="dataset (.h5) to imitate"),
    out: Path = typer.Option(..., "--out", help="run folder"),
    selection: Path = typer.Option(None, help="selection.npz: train on the kept frames (EIL)"),
    use_state: bool = typer.Option(False, "--use-state", help="also feed gripper pos/vel"),
    state_velocity: bool = typer.Option(
        True, "--state-velocity/--no-state-velocity", help="with --use-state: velocity too"
    ),
    backbone: str = typer.Option("resnet18", help="resnet18 (paper) or conv (quick CPU runs)"),
    backbone_weights: Path = typer.Option(None, help="local ResNet-18 state dict"),
    epochs: int = typer.Option(20),
    steps: int = typer.Option(None, help="total optimizer steps (overrides --epochs)"),
    batch_size: int = typer.Option(32),
    lr: float = typer.Option(3e-4),
    loss: str = typer.Option("l2", help="continuous actions: l2 (paper) or huber"),
    val_demos: int = typer.Option(4, help="demos held out for validation"),
    augment: bool = typer.Option(True, "--augment/--no-augment", help="crop + colour jitter"),
    seed: int = typer.Option(0),
    device: str = typer.Option("auto", help="auto, cpu or cuda"),
    force: bool = typer.Option(False, "--force"),
    resume: bool = typer.Option(False, "--resume"),
) -> None:
    """Behaviour cloning: all frames (BC), a selection (EIL) or perfect demos (Oracle)."""

    from eil.config import validate_options
    from eil.policy.train import BCTrainConfig, train_policy

    cfg = validate_options(BCTrainConfig, locals(), "train options")
    with _LazyBar(unit="batch", desc="train") as bar:

        def on_batch(epoch, b, loss):
            bar.update(1, epoch=epoch + 1, loss=f"{loss:.4f}")

        m = train_policy(cfg, out, force=force, resume=resume, on_batch=on_batch)
    final = m["final"]
    print(
        f"trained {m['epochs']} epochs on {m['train_frames']} frames in {m['train_seconds']:.0f} s"
        f" ({m['images_per_s']:.0f} images/s); val {final}; wrote {out}/best.pt, last.pt"
    )


@app.command("eval")
def eval_(
    out: Path = typer.Option(..., "--out", help="run folder"),
    robot: str = typer.Option("sim", help="evaluation runs on the sim"),
    task: str = typer.Option("reach"),
    policy: str = typer.Option(..., help="policy run folder or .pt, or 'random'"),
    episodes: int = typer.Option(50),
    seeds: int = typer.Option(3),
    videos: int = typer.Option(0, help="rollout videos to write (seed 0)"),
    action_space: str = typer.Option(None, help="for --policy random: continuous or discrete"),
    image_size: int = typer.Option(84, help="for --policy random"),
    runtime: str = typer.Option("auto", help="policy inference: auto, onnx or torch"),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Success rate and minimum distance over seeds x episodes on the sim."""

    from eil.config import validate_options
    from eil.policy.evaluate import EvalConfig, evaluate, format_results

    if robot != "sim":
        raise EilError(f"eil eval runs on --robot sim (use eil deploy for {robot!r})")
    if policy == "random" and action_space is None:
        action_space = "continuous"
    cfg = validate_options(
        EvalConfig,
        locals(),
        "eval options",
        action_space=action_space if policy == "random" else None,
    )
    with _LazyBar(total=episodes * seeds, unit="ep", desc=f"eval {task}") as bar:
        report = evaluate(cfg, out, force=force, on_episode=lambda i: bar.update(1))
    print(format_results({policy: report}))


@app.command()
def deploy(
    out: Path = typer.Option(..., "--out", help="run folder: steps.jsonl, sent.jsonl, report"),
    robot: str = typer.Option("sim", help="sim or franka"),
    policy: str = typer.Option(..., help="policy run folder or .pt, or 'random'"),
    host: str = typer.Option("172.16.0.2", help="Franka controller IP (--robot franka)"),
    camera: str = typer.Option(None, help="realsense or sim (franka; default realsense)"),
    camera_serial: str = typer.Option(None, help="RealSense serial (default: the first)"),
    task: str = typer.Option(None, help="scene for sim / sim camera (default: the policy's)"),
    max_steps: int = typer.Option(None, help="default 1.2 x the task's demo length"),
    dry_run: bool = typer.Option(False, "--dry-run", help="compute and log, never move"),
    dynamics_factor: float = typer.Option(0.1, help="fraction of the arm's limits"),
    action_space: str = typer.Option(None, help="for --policy random"),
    seed: int = typer.Option(0),
    runtime: str = typer.Option("auto", help="policy inference: auto, onnx or torch"),
    force: bool = typer.Option(False, "--force"),
) -> None:
    """Run a policy on the sim or the real arm through the evaluation control loop."""
    from eil.config import validate_options
    from eil.deploy import DeployConfig
    from eil.deploy import deploy as run_deploy

    cfg = validate_options(DeployConfig, locals(), "deploy options")
    with _LazyBar(unit="step", desc=f"deploy {robot}") as bar:
        report = run_deploy(cfg, out, force=force, on_step=lambda n: bar.update(1))
    print(json.dumps({k: v for k, v in report.items() if k != "metrics"}))
    if "metrics" in report:
        print("task metrics:", json.dumps(report["metrics"]))


@app.command("run")
def run_pipeline(
    out: Path = typer.Option(..., "--out", help="run folder (stages reused on rerun)"),
    task: str = typer.Option("reach", help="reach, push or stir"),
    profile: str = typer.Option("quick", help="quick (this CPU), paper (GPU), tiny, or a YAML"),
    device: str = typer.Option("auto", help="auto, cpu or cuda"),
    force: bool = typer.Option(False, "--force", help="start over"),
) -> None:
    """The whole pipeline: collect, embed, align (UVA), train EIL/BC/Oracle, evaluate."""
    from eil.pipeline import Pipeline, load_profile

    prof = load_profile(profile)
    result = Pipeline(task, prof, out, force=force, device=device).run()
    print()
    print(result["table"])
    print(f"wrote {out}/results.md, results.json")


def main() -> None:
    try:
        # non-standalone: typer returns an exit code (130 after Ctrl-C) instead of exiting
        code = app(standalone_mode=False)
        if isinstance(code, int) and code != 0:
            if code == 130:
                print("interrupted (no half-written file is left behind)", file=sys.stderr)
            sys.exit(code)
    except EilError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except (KeyboardInterrupt, typer.Abort):
        print("interrupted (no half-written file is left behind)", file=sys.stderr)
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

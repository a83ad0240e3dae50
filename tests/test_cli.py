import os
import signal
import subprocess
import sys
import time
import weakref
from pathlib import Path

import h5py
import pytest
import typer.main
from cli_runner import EIL, run_eil, started_workers, writing_into

import eil.cli as cli
from eil import interrupts
from eil.cli import app
from eil.embed.temporal import TemporalConfig
from eil.embed.train import EmbedTrainConfig
from eil.policy.train import BCTrainConfig
from eil.stages.deploy import DeployConfig
from eil.stages.evaluate import EvalConfig


def test_collect_info_video(tmp_path):
    out = tmp_path / "reach.h5"
    r = run_eil(
        "collect", "--robot", "sim", "--task", "reach", "--episodes", "2", "--out", str(out)
    )
    assert r.returncode == 0, r.stderr
    assert "extraneous" in r.stdout and out.is_file()
    r = run_eil("info", str(out), "--json")
    assert r.returncode == 0 and '"episodes": 2' in r.stdout
    for name in ("ep.mp4", "ep.png"):
        r = run_eil("video", str(out), "--episode", "1", "--out", str(tmp_path / name))
        assert r.returncode == 0, r.stderr
        assert (tmp_path / name).stat().st_size > 1000


@pytest.mark.parametrize(
    "args, message",
    [
        (["collect", "--task", "fold"], "'fold' is not one of 'reach', 'push', 'stir'"),
        (["collect", "--robot", "ur5"], "unknown robot 'ur5'"),
        (["collect", "--episodes", "0"], "--episodes must be at least 1"),
        (["collect", "--action-space", "joint"], "Invalid value for '--action-space'"),
        (["collect", "--image-size", "4"], "image_size"),
    ],
)
def test_collect_bad_input_is_one_line(tmp_path, args, message):
    out = tmp_path / "x.h5"
    r = run_eil(*args, "--out", str(out))
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in r.stderr
    assert not out.exists()


def test_existing_out_needs_force(tmp_path):
    out = tmp_path / "x.h5"
    out.write_text("keep")
    r = run_eil("collect", "--episodes", "1", "--out", str(out))
    assert r.returncode != 0 and "already exists" in r.stderr
    assert out.read_text() == "keep"


def test_unwritable_folder(tmp_path):
    r = run_eil("collect", "--episodes", "1", "--out", str(tmp_path / "no" / "x.h5"))
    assert r.returncode != 0 and "does not exist" in r.stderr.strip()


@pytest.mark.parametrize("kind", ["missing", "text", "foreign"])
def test_info_rejects_bad_files(tmp_path, kind):
    path = tmp_path / "f.h5"
    if kind == "text":
        path.write_text("not hdf5")
    elif kind == "foreign":
        with h5py.File(path, "w") as f:
            f["x"] = [1, 2, 3]
    r = run_eil("info", str(path))
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in r.stderr


def _terminal_like():
    """Own process group, SIGINT at its default (a harness may start us with it ignored)."""
    os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_leaves_nothing_behind(tmp_path):
    out = tmp_path / "big.h5"
    proc = subprocess.Popen(
        [*EIL, "collect", "--episodes", "400", "--workers", "2", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_terminal_like,
    )
    deadline = time.time() + 120
    while time.time() < deadline and not (
        writing_into(proc.pid, tmp_path) and len(started_workers(proc.pid)) >= 2
    ):
        assert proc.poll() is None, proc.communicate()[1]
        time.sleep(0.2)
    time.sleep(2.0)  # a few episodes into the (anonymous) output file
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the whole process group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no target, no temporary file
    # no orphaned workers keep running
    time.sleep(0.5)
    ps = subprocess.run(["ps", "-eo", "args"], capture_output=True, text=True).stdout
    assert str(out) not in ps


def test_ctrl_c_that_python_swallows_still_stops_the_work(monkeypatch):
    """Python drops an exception raised in a weakref callback; a Ctrl-C landing there (seen
    in CI, in the executor's bookkeeping) must still stop the next progress update."""

    monkeypatch.setattr(interrupts, "_interrupted", False)
    dropped = []
    monkeypatch.setattr(sys, "unraisablehook", lambda info: dropped.append(info.exc_type))

    class Owner:
        pass

    owner = Owner()
    ref = weakref.ref(owner, lambda _: interrupts.on_signal(signal.SIGINT, None))
    del owner  # the callback raises KeyboardInterrupt, which Python drops
    assert ref() is None and dropped == [KeyboardInterrupt]
    with cli.LazyBar(total=3, disable=True) as bar, pytest.raises(KeyboardInterrupt):
        bar.update()


def test_help_lists_commands():
    r = run_eil("--help")
    assert r.returncode == 0
    assert all(c in r.stdout for c in ("collect", "info", "video"))
    assert os.linesep in r.stdout


def test_every_option_defaults_to_its_configs_default():
    """A command's option that fills a config field defaults to that field's default, so
    the config is where a default is decided and ``eil X`` runs what the pipeline's
    ``X`` stage runs (an option the user must give is left out)."""

    group = typer.main.get_command(app)
    commands = {
        ("embed", "train"): EmbedTrainConfig,
        ("embed", "temporal"): TemporalConfig,
        ("train",): BCTrainConfig,
        ("eval",): EvalConfig,
        ("deploy",): DeployConfig,
    }
    checked = 0
    for names, model in commands.items():
        command = group
        for name in names:
            command = command.commands[name]
        for param in command.params:
            field = model.model_fields.get(param.name)
            if field is None or field.is_required() or param.required:
                continue
            default = field.get_default(call_default_factory=True)
            cli = str(param.default) if isinstance(default, Path) else param.default
            assert cli == (str(default) if isinstance(default, Path) else default), (
                f"eil {' '.join(names)} --{param.name.replace('_', '-')}: {param.default!r}, "
                f"{model.__name__}.{param.name}: {default!r}"
            )
            checked += 1
    assert checked >= 40, checked


def test_deploy_names_the_camera_that_films_the_scene():
    """The report and the trial prompt read one answer: the sim films itself, the arm by
    default the RealSense, whose scene a person sets up again between trials."""

    cases = [
        ({}, "sim", False),
        ({"robot": "franka"}, "realsense", True),
        ({"robot": "franka", "camera": "sim"}, "sim", False),
        ({"robot": "franka", "camera": "realsense"}, "realsense", True),
    ]
    for given, camera, real in cases:
        cfg = DeployConfig(**given)
        assert (cfg.camera_name, cfg.real_scene) == (camera, real), given

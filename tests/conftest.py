import numpy as np
import pytest
from cli_runner import run_eil, run_in_process

from eil.robots import make_robot


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture
def sim_robot():
    robot = make_robot("sim", task="reach")
    with robot:
        yield robot


@pytest.fixture
def eil_cli(monkeypatch, capsys):
    """``eil ARGS`` in this process (``cli_runner.run_in_process``)."""

    return lambda *args, cwd=None: run_in_process(monkeypatch, capsys, *args, cwd=cwd)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """One ``eil run --task reach --profile tiny`` folder for the tests that read a whole
    run (run in a subprocess, as a user runs it); a test that adds to it keeps it whole."""

    out = tmp_path_factory.mktemp("tiny") / "run"
    r = run_eil("run", "--task", "reach", "--profile", "tiny", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    return out

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture
def sim_robot():
    from eil.robots import make_robot

    robot = make_robot("sim", task="reach")
    with robot:
        yield robot


@pytest.fixture
def eil_cli(monkeypatch, capsys):
    """``eil ARGS`` in this process (``cli_runner.run_in_process``)."""
    from cli_runner import run_in_process

    return lambda *args, cwd=None: run_in_process(monkeypatch, capsys, *args, cwd=cwd)

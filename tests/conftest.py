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

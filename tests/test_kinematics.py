import numpy as np
import pytest

from eil.robots import IKError, PandaKinematics, SafetyLimits
from eil.robots.kinematics import DEFAULT_Q, R_DOWN, ModelNotFound
from eil.sim import SimRobot


@pytest.fixture(scope="module")
def kin():
    return PandaKinematics()


def test_fk_matches_pybullet_tcp(kin):
    """Pinocchio and PyBullet load the same URDF: TCP positions agree within 1e-5 m."""
    rng = np.random.default_rng(1)
    robot = SimRobot(task="reach")
    with robot:
        worst = 0.0
        for _ in range(100):
            q = rng.uniform(kin.lower, kin.upper)
            robot._set_joints(q)
            worst = max(worst, float(np.linalg.norm(kin.fk(q) - robot.tcp_pose_bullet())))
    assert worst < 1e-5


def test_ik_reaches_random_workspace_targets(kin):
    rng = np.random.default_rng(2)
    limits = SafetyLimits()
    home = kin.ik(np.array([0.45, 0.0, 0.18]), DEFAULT_Q)
    for _ in range(200):
        target = rng.uniform(limits.workspace_low, limits.workspace_high)
        q = kin.ik(target, home)
        pos, rot = kin.fk_pose(q)
        assert np.linalg.norm(pos - target) < 1e-3
        assert np.linalg.norm(rot - R_DOWN) < 1e-2  # gripper pointing down
        assert np.all(q >= kin.lower - 1e-9) and np.all(q <= kin.upper + 1e-9)


def test_unreachable_target_raises(kin):
    with pytest.raises(IKError, match="did not converge"):
        kin.ik(np.array([1.5, 0.0, 0.3]), np.zeros(7))
    with pytest.raises(IKError):
        kin.ik(np.array([np.nan, 0.0, 0.3]), np.zeros(7))


def test_missing_urdf_is_clear(tmp_path):
    with pytest.raises(ModelNotFound, match="URDF not found"):
        PandaKinematics(tmp_path / "nope.urdf")

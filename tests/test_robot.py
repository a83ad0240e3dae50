import numpy as np
import pytest

from eil.robots import (
    ActionError,
    ActionSpace,
    NotConnected,
    SafetyLimits,
    UnsafeCommand,
    available_robots,
    make_robot,
)
from eil.robots.loop import run_episode
from eil.robots.registry import UnknownRobot
from eil.sim import SimRobot
from eil.sim.camera import Camera
from eil.sim.robot import TABLE_RGBA


def test_specs_readable_before_connect():
    robot = make_robot(
        "sim", task="push", image_size=64, action_space=ActionSpace("discrete", 0.02)
    )
    assert not robot.connected
    assert robot.observation_spec["rgb"].shape == (64, 64, 3)
    assert robot.observation_spec["joint_pos"].shape == (7,)
    assert robot.action_spec.n == 6


def test_connect_close_idempotent_and_context_manager():
    robot = make_robot("sim")
    robot.connect()
    robot.connect()
    assert robot.connected
    robot.close()
    robot.close()
    assert not robot.connected
    with robot as r:
        assert r.connected
        obs = r.reset(seed=0)
        assert obs.rgb.shape == (84, 84, 3) and obs.rgb.dtype == np.uint8
    assert not robot.connected


def test_methods_need_connection():
    robot = make_robot("sim")
    with pytest.raises(NotConnected):
        robot.observe()
    with pytest.raises(NotConnected):
        robot.act([0, 0, 0])


def test_unknown_robot():
    assert "sim" in available_robots()
    with pytest.raises(UnknownRobot, match="unknown robot 'ur5'"):
        make_robot("ur5")


def test_act_moves_by_the_displacement(sim_robot):
    obs = sim_robot.reset(seed=0)
    applied = sim_robot.act(np.array([0.4, -0.2, 0.2], dtype=np.float32))
    np.testing.assert_allclose(applied.displacement, [0.02, -0.01, 0.01], atol=1e-7)
    assert not applied.clamped
    for _ in range(3):  # let the position controller settle on the target
        sim_robot._execute(applied.joint_target)
    after = sim_robot.observe()
    assert np.linalg.norm(after.ee_pos - (obs.ee_pos + applied.displacement)) < 2e-3


def test_nan_action_refused_and_nothing_moves(sim_robot):
    sim_robot.reset(seed=0)
    before = sim_robot._measured_joints()
    with pytest.raises(ActionError):
        sim_robot.act([np.nan, 0.0, 0.0])
    np.testing.assert_array_equal(before, sim_robot._measured_joints())


def test_target_outside_workspace_is_clamped(sim_robot):
    sim_robot.reset(seed=0)
    low = np.array(sim_robot.safety.workspace_low)
    for _ in range(15):  # drive down into the table
        applied = sim_robot.act([0.0, 0.0, -1.0])
        assert applied.target_pos[2] >= low[2] - 1e-12
    assert applied.clamped
    assert sim_robot.observe().ee_pos[2] > low[2] - 3e-3


def test_joint_jump_refused(sim_robot):
    sim_robot.reset(seed=0)
    q = sim_robot._measured_joints()
    with pytest.raises(UnsafeCommand):
        sim_robot.safety.check_joint_target(
            q, q + 1.0, sim_robot.kinematics.lower - 9, sim_robot.kinematics.upper + 9
        )


def test_a_refused_command_stops_the_loop_or_with_hold_leaves_the_arm_where_it_is(sim_robot):
    """Collection and deployment stop at a command the safety layer refuses; an evaluation
    in the sim holds the arm there, records why, and goes on."""
    obs, saved = sim_robot.reset(seed=0), sim_robot.safety
    sim_robot.safety = SafetyLimits(max_joint_step_rad=1e-6)  # every move a jump
    try:

        def policy(o):
            return [1.0, 0.0, 0.0], {}

        with pytest.raises(UnsafeCommand, match="in one step"):
            run_episode(sim_robot, policy, obs, 3)
        log = run_episode(sim_robot, policy, obs, 3, hold=True)
        assert len(log) == 3 and all(st.applied is None for st in log.steps)
        assert all("in one step" in st.info["refused"] for st in log.steps)
        np.testing.assert_allclose(log.final_obs.ee_pos, obs.ee_pos, atol=1e-4)
    finally:
        sim_robot.safety = saved


def test_two_sims_side_by_side_are_independent():
    a, b = make_robot("sim"), make_robot("sim")
    with a, b:
        a.reset(seed=0)
        b.reset(seed=0)
        for _ in range(5):
            a.act([1.0, 0.0, 0.0])
        assert a.observe().ee_pos[0] > b.observe().ee_pos[0] + 0.1
        np.testing.assert_allclose(b.observe().ee_pos, b.kinematics.fk(b.home_q), atol=1e-3)


def test_render_modes_and_image_size():
    with make_robot("sim", image_size=48, render="visual") as robot:
        assert robot.reset(seed=0).rgb.shape == (48, 48, 3)
    with pytest.raises(Exception, match="render"):
        make_robot("sim", render="raytrace")


def test_fast_render_composite_equals_full_render():
    """The table is drawn once and composited behind each frame: same pixels as drawing it."""

    with make_robot("sim", task="push") as robot:
        robot.reset(seed=3)
        for i in range(8):
            robot.act([0.3, 0.5, -0.6] if i < 4 else [-0.5, -0.4, 0.2])
            fast = robot.camera.render()
            robot.client.changeVisualShape(robot.table, -1, rgbaColor=TABLE_RGBA)
            full = Camera(robot.client, robot.image_size, robot.camera_config).render()
            robot.client.changeVisualShape(robot.table, -1, rgbaColor=[0, 0, 0, 0])
            np.testing.assert_array_equal(fast, full)


@pytest.mark.parametrize("task", ["push", "reach"])
def test_sim_camera_arm_pushes_the_cube_the_real_arm_pushes(task):
    """The sim camera of the real arm (``SimRobot.mirror``) shows the arm at the measured
    joints; on Push it gets there through the physics, so a sweep of the real arm through
    the cube pushes the sim's cube along as it would push a real one; on Reach, with nothing
    to push, the arm is set there."""

    with SimRobot(task=task, image_size=32) as sim:
        sim.reset(seed=0)
        state = sim.task.state()
        start = state.object_pos if task == "push" else state.goal
        q = sim._measured_joints()
        path = [start + np.array([dx, 0.0, 0.0]) for dx in np.arange(-0.06, 0.061, 0.02)]
        path = [np.array([p[0], p[1], 0.02]) for p in path]
        for target in path:
            q = sim.kinematics.ik(target, q)
            sim.mirror(q)
            assert np.abs(sim._measured_joints() - q).max() < 1e-9  # shown where it is
        if task == "push":  # the gripper went 6 cm past the cube's centre: pushed along x
            moved = sim.task.state().object_pos - start
            assert moved[0] > 0.02 and abs(moved[1]) < 0.02, moved

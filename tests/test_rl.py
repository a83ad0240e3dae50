import warnings

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from eil import EilError
from eil.config import load_task_config
from eil.data.dataset import Dataset
from eil.policy.agent import STATE_POLICY, StateAgent
from eil.robots.safety import SafetyLimits
from eil.robots.task import STATE_DIM, TaskState, low_level_state
from eil.sim.env import SimEnv
from eil.stages.collect import collect, make_config
from eil.stages.rilco import (
    CoDiscriminators,
    RILCoConfig,
    demo_pairs,
    pseudo_negatives,
    sigmoid_loss,
)
from eil.stages.rl import EmbeddingReward, embedding_reward, goal_embedding, reward_check


@pytest.mark.parametrize("task,space", [("reach", "continuous"), ("push", "discrete")])
def test_the_env_passes_gymnasiums_checker(task, space):
    env = SimEnv(task, space, image_size=16, max_steps=5)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # clean: no warning either
            check_env(env, skip_render_check=True)
        obs, _ = env.reset(seed=3)
        again, _ = env.reset(seed=3)
        np.testing.assert_array_equal(obs, again)  # the seed picks the scene
        assert obs.shape == (STATE_DIM,)
        for t in range(5):
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            assert reward <= 0 and not terminated and truncated == (t == 4)
    finally:
        env.close()


def test_a_step_the_safety_layer_refuses_leaves_the_gripper_and_the_episode_going():
    """Exploration reaches corners where a joint would jump: the env sends nothing there,
    as the arm would, and training goes on (it stopped a Push run's RL seed before)."""
    env = SimEnv("reach", "continuous", image_size=16, max_steps=3)
    try:
        before, _ = env.reset(seed=3)
        env.robot.safety = SafetyLimits(max_joint_step_rad=1e-6)  # every move a jump
        after, reward, terminated, truncated, info = env.step(np.ones(3, np.float32))
        assert "would move" in info["refused"] and env.refused == 1
        np.testing.assert_allclose(after, before, atol=1e-4)  # the gripper did not move
        assert reward <= 0 and not terminated and not truncated
        env.robot.safety = SafetyLimits()
        moved, _, _, _, info = env.step(np.ones(3, np.float32))
        assert "refused" not in info and env.refused == 1
        assert np.abs(moved - after).max() > 1e-3
    finally:
        env.close()


def test_the_reward_is_the_negative_distance_to_the_mean_last_frame_embedding():
    demos = [np.array([[9.0, 9.0], [1.0, 0.0]]), np.array([[5.0, 5.0], [3.0, 2.0], [3.0, 4.0]])]
    goal = goal_embedding(demos)
    np.testing.assert_allclose(goal, [2.0, 2.0])  # the last frames: (1, 0) and (3, 4)
    assert embedding_reward(np.array([5.0, 6.0]), goal) == pytest.approx(-5.0)  # 3-4-5
    frame = object()

    class Encoder:  # embeds every frame at (2, 2) + the action
        def __call__(self, rgb, action, ee_pos, ee_vel):
            assert rgb is frame
            return np.array([2.0, 2.0]) + action

    obs = type("Obs", (), {"rgb": frame, "ee_pos": None, "ee_vel": None})()
    reward = EmbeddingReward(Encoder(), goal)
    assert reward(obs, np.array([0.0, 0.0])) == 0.0
    assert reward(obs, np.array([0.6, 0.8])) == pytest.approx(-1.0)


def test_the_reward_check_tells_a_reward_that_leads_to_the_goal_from_one_that_does_not():
    distances = np.linspace(0.30, 0.01, 200)  # metres, one a visited frame
    good = reward_check(-distances, distances, success_m=0.05)
    assert good["rank_correlation"] == pytest.approx(1.0)
    assert good["distance_at_best_reward_m"] == pytest.approx(distances[-2:].mean())
    assert good["closest_m"] == pytest.approx(0.01) and good["frames"] == 200
    assert good["success_share"] == pytest.approx(np.mean(distances < 0.05))
    # a reward highest far from the goal (what a goal embedding that does not tell the
    # goal's place from others gives): maximising it leads away
    bad = reward_check(distances, distances, success_m=0.05)
    assert bad["rank_correlation"] == pytest.approx(-1.0)
    assert bad["distance_at_best_reward_m"] == pytest.approx(distances[:2].mean())
    assert "action_rank_correlation" not in good  # given no action lengths
    # a reward that pays for holding still, wherever the gripper is
    lengths = np.random.default_rng(0).uniform(0, 1, 200)
    still = reward_check(-lengths, distances, success_m=0.05, action_lengths=lengths)
    assert still["action_rank_correlation"] == pytest.approx(1.0)
    assert abs(still["rank_correlation"]) < 0.2
    flat = reward_check(np.zeros(200), distances, success_m=0.05)
    # no order at all (Spearman's is undefined) and nowhere it leads
    assert flat["rank_correlation"] is None and flat["distance_at_best_reward_m"] is None
    with pytest.raises(ValueError, match="3 rewards, 2 distances: needs one distance"):
        reward_check(np.zeros(3), np.zeros(2), success_m=0.05)
    with pytest.raises(ValueError, match="3 action lengths"):
        reward_check(np.zeros(2), np.zeros(2), success_m=0.05, action_lengths=np.zeros(3))
    with pytest.raises(ValueError, match="at least 2 frames"):
        reward_check(np.zeros(1), np.zeros(1), success_m=0.05)


def _judged_distance(task: str, state: np.ndarray) -> float:
    """The distance each task's success is judged by, from the low-level state (gripper,
    goal, object: eil.robots.task.low_level_state), written out by hand."""
    ee, goal, cube = state[:3], state[3:6], state[6:9]
    if task == "reach":
        return float(np.linalg.norm(ee - goal))
    if task == "push":  # on the table plane
        return float(np.linalg.norm(cube[:2] - goal[:2]))
    radial = np.linalg.norm(ee[:2] - goal[:2]) - load_task_config("stir").orbit_radius_m
    return float(np.hypot(radial, ee[2] - goal[2]))


@pytest.mark.parametrize("task", ["reach", "push", "stir"])
def test_the_env_tells_each_steps_task_distance_whatever_its_reward(task):
    env = SimEnv(task, "continuous", image_size=16, max_steps=2, reward=lambda *a: 0.0)
    try:
        state, _ = env.reset(seed=3)
        _, reward, _, _, info = env.step(np.ones(3, np.float32))  # a full step: it moves
        assert reward == 0.0
        # of the frame the action was taken from, not of the one it led to
        assert info["task_distance"] == pytest.approx(_judged_distance(task, state), abs=1e-6)
        after, _, _, _, _ = env.step(np.zeros(3, np.float32))
        assert np.linalg.norm(after[:3] - state[:3]) > 0.005  # the gripper did move
    finally:
        env.close()


def test_low_level_state():
    s = low_level_state(np.array([1, 2, 3.0]), TaskState(goal=np.array([4, 5, 6.0])))
    np.testing.assert_array_equal(s, [1, 2, 3, 4, 5, 6, 0, 0, 0])
    s = low_level_state(np.zeros(3), TaskState(np.ones(3), object_pos=np.full(3, 2.0)))
    np.testing.assert_array_equal(s[6:], [2, 2, 2])


def test_rilco_pseudo_labels_what_the_other_discriminator_calls_not_expert():
    pool = torch.tensor([[3.0], [-1.0], [-4.0], [2.0], [-2.0]])
    other = torch.nn.Identity()  # scores a pair by its one feature
    np.testing.assert_array_equal(pseudo_negatives(other, pool, 2)[:, 0], [-4.0, -2.0])
    np.testing.assert_array_equal(pseudo_negatives(other, pool, 9)[:, 0], [-4.0, -2.0, -1.0])
    z = torch.tensor([0.3, -1.2])
    assert float(sigmoid_loss(z) + sigmoid_loss(-z)) == pytest.approx(1.0)  # symmetric


def test_rilco_discriminators_tell_demos_from_an_agent_at_the_scale_of_centimetres():
    """Reach-like pairs: a gripper a few centimetres from its goal, the demos stepping
    towards it, the agent anywhere. The discriminators see them standardised, and learn the
    difference under the gradient penalty (on raw centimetres its unit gradient could not
    part them: the loss stayed at chance, 1.0)."""

    rng = np.random.default_rng(0)
    ee = rng.uniform(-0.05, 0.05, (2000, 3))
    goal = rng.uniform(-0.05, 0.05, (2000, 3))
    expert = np.concatenate([ee, goal, np.zeros((2000, 3)), 5 * (goal - ee)], 1)
    agent = expert.copy()
    agent[:, 9:] = rng.uniform(-0.5, 0.5, (2000, 3))
    torch.manual_seed(0)
    cfg = RILCoConfig(data="demos.h5")  # the shipped knobs
    co = CoDiscriminators(expert.astype(np.float32), cfg, np.random.default_rng(0))
    loss = co.update(agent[:1024].astype(np.float32), epochs=cfg.warmup_epochs)
    held_expert, held_agent = expert[1024:1500], agent[1500:]
    gap = np.mean([co.reward(p) for p in held_expert.astype(np.float32)]) - np.mean(
        [co.reward(p) for p in held_agent.astype(np.float32)]
    )
    assert loss < 0.9 and gap > 0.2, (loss, gap)


def test_rilco_demo_pairs_are_the_recorded_states_and_actions(tmp_path):
    data = collect(make_config("push", episodes=2, image_size=16), tmp_path / "p.h5")
    pairs = demo_pairs(data, "continuous")
    with Dataset(data) as ds:
        ep = ds[0]
        n = len(ep)
        np.testing.assert_allclose(pairs[:n, :3], ep.obs("ee_pos"), atol=1e-6)
        np.testing.assert_allclose(pairs[:n, 3:6], np.tile(ep.attrs["goal"], (n, 1)), atol=1e-6)
        np.testing.assert_allclose(pairs[:n, 6:9], ep.privileged("object_pos"), atol=1e-6)
        np.testing.assert_allclose(pairs[:n, 9:], ep.actions, atol=1e-6)
        assert len(pairs) == n + len(ds[1])


def test_a_broken_state_policy_record_is_one_line(tmp_path):
    (tmp_path / STATE_POLICY).write_text('{"algo": "sac"}')
    with pytest.raises(EilError, match="not a state policy's record"):
        StateAgent(tmp_path)
    (tmp_path / STATE_POLICY).write_text("{")
    with pytest.raises(EilError, match=STATE_POLICY):
        StateAgent(tmp_path)

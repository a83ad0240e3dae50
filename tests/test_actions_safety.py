import numpy as np
import pytest

from eil.robots import DISCRETE_MOVES, ActionError, ActionSpace, SafetyLimits, UnsafeCommand


def test_continuous_displacement_scales_and_clips():
    space = ActionSpace("continuous", 0.05)
    np.testing.assert_allclose(space.to_displacement([1, -0.5, 0]), [0.05, -0.025, 0])
    np.testing.assert_allclose(space.to_displacement([3, -2, 0.2]), [0.05, -0.05, 0.01])


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0], [1, 2], [[1, 2, 3]]])
def test_continuous_rejects_malformed(bad):
    with pytest.raises(ActionError):
        ActionSpace("continuous").to_displacement(bad)


def test_discrete_moves_are_axis_steps():
    space = ActionSpace("discrete", 0.02)
    expected = {
        "front": [1, 0, 0],
        "back": [-1, 0, 0],
        "left": [0, 1, 0],
        "right": [0, -1, 0],
        "up": [0, 0, 1],
        "down": [0, 0, -1],
    }
    for i, name in enumerate(DISCRETE_MOVES):
        np.testing.assert_allclose(space.to_displacement(i), np.array(expected[name]) * 0.02)
        np.testing.assert_allclose(space.to_displacement(name), np.array(expected[name]) * 0.02)


@pytest.mark.parametrize("bad", [6, -1, 1.5, np.nan, "sideways", [1, 2]])
def test_discrete_rejects_malformed(bad):
    with pytest.raises(ActionError):
        ActionSpace("discrete").to_displacement(bad)


@pytest.mark.parametrize("kind", ["continuous", "discrete"])
def test_from_displacement_round_trips_dominant_direction(kind, rng):
    space = ActionSpace(kind, 0.05)
    for _ in range(50):
        d = rng.normal(size=3) * 0.03
        back = space.to_displacement(space.from_displacement(d))
        if kind == "continuous":
            np.testing.assert_allclose(back, np.clip(d, -0.05, 0.05), atol=1e-7)
        else:
            axis = int(np.argmax(np.abs(d)))
            assert np.flatnonzero(back).tolist() == [axis]
            assert np.sign(back[axis]) == np.sign(d[axis])


def test_bad_action_space_config():
    with pytest.raises(ActionError, match="unknown action space"):
        ActionSpace("joint")
    with pytest.raises(ActionError, match="step_m"):
        ActionSpace("continuous", -0.1)


def test_clamp_target_limits_step_and_box():
    limits = SafetyLimits()
    current = np.array([0.5, 0.0, 0.2])
    safe, clamped = limits.clamp_target(current, current + [0.2, 0, 0])
    assert clamped and np.isclose(np.linalg.norm(safe - current), limits.max_step_m)
    safe, clamped = limits.clamp_target(np.array([0.5, 0, 0.02]), np.array([0.5, 0, -0.02]))
    assert clamped and safe[2] == limits.workspace_low[2]
    safe, clamped = limits.clamp_target(current, current + [0.01, 0, 0])
    assert not clamped
    with pytest.raises(UnsafeCommand):
        limits.clamp_target(current, np.array([np.nan, 0, 0]))


def test_joint_target_checks():
    limits = SafetyLimits(max_joint_step_rad=0.5)
    lower, upper = -np.ones(7), np.ones(7)
    q = np.zeros(7)
    limits.check_joint_target(q, q + 0.1, lower, upper)
    with pytest.raises(UnsafeCommand, match="outside"):
        limits.check_joint_target(q, np.full(7, 1.2), lower, upper)
    with pytest.raises(UnsafeCommand, match="in one step"):
        limits.check_joint_target(q, np.r_[0.7, np.zeros(6)], lower, upper)
    with pytest.raises(UnsafeCommand, match="non-finite"):
        limits.check_joint_target(q, np.r_[np.nan, np.zeros(6)], lower, upper)


def test_safety_config_rejects_inverted_box():
    with pytest.raises(ValueError):
        SafetyLimits(workspace_low=(0.5, 0, 0), workspace_high=(0.4, 1, 1))

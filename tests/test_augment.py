import numpy as np
import pytest
import torch

from eil import EilError
from eil.config import load_task_config
from eil.nets import augment
from eil.policy.augment import mirror
from eil.policy.train import BCTrainConfig, train_policy
from eil.sim import SimRobot
from eil.stages.collect import collect, make_config


def test_augment_changes_images_but_keeps_shape_and_is_seeded():
    rgb = torch.randint(0, 255, (4, 32, 32, 3), dtype=torch.uint8)
    a = augment(rgb, torch.Generator().manual_seed(0))
    b = augment(rgb, torch.Generator().manual_seed(0))
    assert a.shape == rgb.shape and a.dtype == torch.uint8
    assert torch.equal(a, b) and not torch.equal(a, rgb)
    # without a crop (min_scale 1) only the colours change: the picture stays in place
    c = augment(rgb, torch.Generator().manual_seed(0), min_scale=1.0, jitter=0.0)
    assert torch.equal(c, rgb)


def test_augment_draws_once_per_group():
    """The encoders' training augments a video with one crop and one colour change for all
    of its frames, so the frames keep their motion relative to each other."""
    one = torch.randint(0, 255, (1, 32, 32, 3), dtype=torch.uint8)
    rgb = one.expand(6, -1, -1, -1).contiguous()
    groups = torch.tensor([0, 0, 0, 1, 1, 1])
    out = augment(rgb, torch.Generator().manual_seed(0), groups=groups)
    assert torch.equal(out[0], out[1]) and torch.equal(out[0], out[2])
    assert torch.equal(out[3], out[5]) and not torch.equal(out[0], out[3])
    # each frame its own draw without groups
    each = augment(rgb, torch.Generator().manual_seed(0))
    assert not torch.equal(each[0], each[1])


@pytest.mark.parametrize("kind", ["continuous", "discrete"])
def test_mirror_flips_image_state_and_action_of_about_half_the_frames(kind):
    n = 400
    rgb = torch.randint(0, 255, (n, 8, 8, 3), dtype=torch.uint8)
    states = torch.randn(n, 6)
    actions = torch.rand(n, 3) * 2 - 1 if kind == "continuous" else torch.randint(0, 6, (n,))
    r, s, a = mirror(rgb, states, actions, torch.Generator().manual_seed(0))
    flipped = ~(r == rgb).flatten(1).all(1)
    assert 0.4 < flipped.float().mean() < 0.6
    f, k = flipped, ~flipped
    assert torch.equal(r[f], rgb[f].flip(2)) and torch.equal(r[k], rgb[k])
    assert torch.equal(s[k], states[k])
    assert torch.equal(s[f][:, [1, 4]], -states[f][:, [1, 4]])
    assert torch.equal(s[f][:, [0, 2, 3, 5]], states[f][:, [0, 2, 3, 5]])
    if kind == "continuous":
        assert torch.equal(a[f], actions[f] * torch.tensor([1.0, -1.0, 1.0]))
    else:  # front, back, left, right, up, down: left and right swap, the rest stay
        assert torch.equal(a[f], torch.tensor([0, 1, 3, 2, 4, 5])[actions[f]])
    assert torch.equal(a[k], actions[k])


def test_mirrored_scene_is_the_mirror_image():
    """What ``mirror_symmetric: true`` claims, for each task that says it: move the goal and
    the cube to the other side of the robot's xz plane, and they are filmed where the mirror
    image of the scene shows them. (The arm at its start pose stands in that plane, but its
    hand is turned 45 degrees: in a mirror it turns the other way, a difference a policy
    trained on both has to learn to ignore.)"""

    for task in ("reach", "push", "stir"):
        cfg = load_task_config(task)
        if not cfg.mirror_symmetric:
            assert task == "stir"  # it stirs one way round
            continue
        robot = SimRobot(task=cfg, image_size=84).connect()
        try:
            robot.reset(seed=7)
            c = robot.client
            names = ("marker", "footprint", "cube")
            bodies = [b for b in (getattr(robot.task, n, None) for n in names) if b is not None]
            places = [c.getBasePositionAndOrientation(b) for b in bodies]
            before = robot.render().astype(int)
            for body, ((x, y, z), quat) in zip(bodies, places, strict=True):
                c.resetBasePositionAndOrientation(body, [x, -y, z], quat)
            after = robot.render().astype(int)
            for body, (_, quat) in zip(bodies, places, strict=True):
                c.resetBasePositionAndOrientation(body, [0, 0, -5], quat)
            empty = robot.render().astype(int)
        finally:
            robot.close()
        # the goal's and the cube's pixels, now and in the mirror image of before, give or
        # take a pixel sideways (where the lens centre falls)
        now = np.abs(after - empty).max(-1) > 40
        mirrored = (np.abs(before - empty).max(-1) > 40)[:, ::-1]

        def widened(mask):
            return np.any([np.roll(mask, dx, axis=1) for dx in (-1, 0, 1)], axis=0)

        assert now.sum() >= 10, (task, now.sum())
        assert (now & widened(mirrored)).sum() > 0.9 * now.sum(), task
        assert (mirrored & widened(now)).sum() > 0.9 * mirrored.sum(), task


def test_training_refuses_mirror_for_a_task_that_is_not_symmetric(tmp_path):
    stir = collect(make_config("stir", episodes=2, image_size=32), tmp_path / "s.h5")
    cfg = BCTrainConfig(data=stir, backbone="conv", steps=2, val_demos=0, mirror=True)
    with pytest.raises(EilError, match="mirror_symmetric: true"):
        train_policy(cfg, tmp_path / "p")
    reach = collect(make_config("reach", episodes=2, image_size=32), tmp_path / "r.h5")
    cfg = BCTrainConfig(data=reach, backbone="conv", steps=2, val_demos=0, mirror=True)
    assert train_policy(cfg, tmp_path / "q")["steps"] == 2

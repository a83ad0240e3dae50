"""The self-supervised auxiliary targets (eil/embed/targets.py), from recorded gripper
positions: remaining fraction, hindsight, contact; and that every --aux option has one."""

import re
from typing import get_args

import torch

from eil.embed.targets import TARGETS, TargetName, contact, hindsight, remaining
from eil.embed.temporal import TemporalConfig
from eil.embed.train import EmbedTrainConfig


def test_remaining_fraction_target():
    pos = torch.tensor([[0.0, 0, 0], [0.3, 0, 0], [0.1, 0, 0], [1.0, 0, 0]])  # astray at 1
    r = remaining(pos)
    assert torch.allclose(r, torch.tensor([1.0, 0.7, 0.9, 0.0]))


def test_hindsight_targets_from_this_frame_or_where_its_action_leads():
    pos = torch.tensor([[0.0, 0, 0], [0.1, 0, 0], [0.3, 0, 0], [0.6, 0, 0]])
    idx = torch.tensor([0, 2, 3])
    now = hindsight(pos, idx, 0)[:, 0]
    nxt = hindsight(pos, idx, 1)[:, 0]  # the last frame has nowhere further to go
    assert torch.allclose(now, torch.tensor([6.0, 3.0, 0.0]))
    assert torch.allclose(nxt, torch.tensor([5.0, 0.0, 0.0]))


def test_every_aux_option_has_a_target(eil_cli):
    options = set(get_args(EmbedTrainConfig.model_fields["aux"].annotation))
    assert options == {"none", *TARGETS}

    assert set(get_args(TargetName)) == set(TARGETS)
    assert set(get_args(TemporalConfig.model_fields["target"].annotation)) == set(TARGETS)
    # the CLI's help names them by hand (importing torch there would slow every command)
    for command in ("train", "temporal"):
        words = set(re.split(r"[^\w-]+", eil_cli("embed", command, "--help").stdout))
        assert set(TARGETS) <= words, (command, set(TARGETS) - words)


def test_contact_target_follows_the_approach_then_the_travel_at_the_table():
    # down from 0.2 m to the table (0.02 m) at frame 2, 0.3 m along it, then up again
    pos = torch.tensor(
        [
            [0.0, 0, 0.2],
            [0.0, 0, 0.1],
            [0.0, 0, 0.02],
            [0.1, 0, 0.02],
            [0.3, 0, 0.02],
            [0.3, 0, 0.1],
        ]
    )
    t = contact(pos, torch.arange(6), height_m=0.035)
    assert t.shape == (6, 5)
    # approach: from where the action leads (the next frame) to the first frame at the table
    assert torch.allclose(t[:, 2], torch.tensor([-0.8, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert torch.allclose(t[2:, :3], torch.zeros(4, 3))
    # the travel at the table still to come: all of it until frame 2, none after frame 4
    assert torch.allclose(t[:, 3], torch.tensor([1.0, 1.0, 1.0, 2 / 3, 0.0, 0.0]))
    assert torch.allclose(t[:, 4], pos[:, 2] / 0.1)
    never = contact(pos + torch.tensor([0, 0, 0.5]), torch.arange(6), height_m=0.035)
    assert torch.allclose(never[:, 3], torch.ones(6))  # never at the table: none done

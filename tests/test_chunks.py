"""Action chunks (ACT): targets of a frame's next steps within its demo, the masked loss, the
agent's temporal ensemble, and a chunked policy trained and run end to end."""

import json

import numpy as np
import pytest
import torch

from eil import EilError
from eil.policy.agent import ChunkEnsemble, PolicyAgent
from eil.policy.augment import mirror
from eil.policy.data import chunk_steps
from eil.policy.model import PolicyConfig, PolicyNet
from eil.policy.train import BCTrainConfig, train_policy
from eil.sim import SimRobot
from eil.stages.collect import collect, make_config
from eil.stages.deploy import DeployConfig, deploy
from eil.stages.evaluate import EvalConfig, evaluate


def test_chunk_steps_follow_each_demo_and_mask_past_its_end():
    idx, exists = chunk_steps(np.array([0, 0, 0, 1, 1, 2]), 3)
    assert idx.tolist() == [[0, 1, 2], [1, 2, 2], [2, 2, 2], [3, 4, 4], [4, 4, 4], [5, 5, 5]]
    assert exists.sum(1).tolist() == [3, 2, 1, 2, 1, 1]
    one, every = chunk_steps(np.array([0, 0, 1]), 1)
    assert one.tolist() == [[0], [1], [2]] and every.all()


@pytest.mark.parametrize("space", ["continuous", "discrete"])
def test_chunk_loss_counts_only_steps_that_exist(space):
    cont = space == "continuous"
    gen = torch.Generator().manual_seed(0)
    net = PolicyNet(PolicyConfig(backbone="conv", image_size=32, action_space=space, chunk=3))
    out = torch.randn(4, 3 * (3 if cont else 6), generator=gen)
    target = (
        torch.randn(4, 3, 3, generator=gen) if cont else torch.randint(0, 6, (4, 3), generator=gen)
    )
    mask = torch.tensor([[1, 1, 1], [1, 1, 0], [1, 0, 0], [1, 1, 1]], dtype=torch.bool)
    other = target.clone()
    other[~mask] = other[~mask] + 1 if cont else (other[~mask] + 1) % 6  # past a demo's end
    assert torch.allclose(net.loss(out, target, mask=mask), net.loss(out, other, mask=mask))
    assert not torch.allclose(net.loss(out, target), net.loss(out, other))
    # chunk 1, masked as training masks it, is the single-step loss: a mean over frames
    single = PolicyNet(PolicyConfig(backbone="conv", image_size=32, action_space=space))
    single.set_action_stats(torch.randn(50, 3, generator=gen) * 0.3 + 0.1)
    out1, t1 = out[:, : 3 if cont else 6], target[:, 0]
    every = torch.ones(4, 1, dtype=torch.bool)
    if cont:
        err = (out1 - t1) / single.action_std
        expected = {"l2": err.pow(2).sum(-1).mean()}
        huber = torch.nn.functional.huber_loss(err, torch.zeros_like(err), reduction="none")
        expected["huber"] = 2 * huber.sum(-1).mean()
    else:
        expected = {"l2": torch.nn.functional.cross_entropy(out1, t1)}
    for kind, value in expected.items():
        assert torch.allclose(single.loss(out1, t1, kind), value)
        assert torch.allclose(single.loss(out1, t1[:, None], kind, mask=every), value)


def test_ensemble_averages_every_prediction_made_for_a_step_and_forgets_on_reset():
    one = ChunkEnsemble(1)
    assert one(np.array([[0.3, -0.1, 0.2]])).tolist() == pytest.approx([0.3, -0.1, 0.2])
    ens = ChunkEnsemble(3, decay=0.0)
    preds = [np.array([[t * 10.0 + k] for k in range(3)]) for t in range(4)]
    got = [float(ens(p)[0]) for p in preds]
    # step t: predictions made at t-2..t for it, i.e. (t-2)*10+2, (t-1)*10+1, t*10
    assert got == pytest.approx([0.0, (1 + 10) / 2, (2 + 11 + 20) / 3, (12 + 21 + 30) / 3])
    ens.reset()
    assert float(ens(preds[3])[0]) == pytest.approx(30.0)
    decayed = ChunkEnsemble(2, decay=1.0)  # the oldest weighs most, as ACT weighs
    decayed(np.array([[1.0], [1.0]]))
    assert float(decayed(np.array([[0.0], [0.0]]))[0]) == pytest.approx(1 / (1 + np.exp(-1)))


def test_mirror_flips_every_step_of_a_chunk():
    gen = torch.Generator().manual_seed(0)
    rgb = torch.zeros(64, 8, 8, 3, dtype=torch.uint8)
    rgb[:, :, :2] = 255  # a bar on the left: a flipped frame has it on the right
    actions = torch.tensor([0.1, 0.2, 0.3]).repeat(64, 4, 1)
    _, _, out = mirror(rgb, torch.zeros(64, 6), actions, gen)
    flipped = out[:, 0, 1] < 0
    assert 10 < int(flipped.sum()) < 54
    assert (out[flipped, :, 1] == -0.2).all() and (out[~flipped, :, 1] == 0.2).all()
    moves = torch.full((64, 4), 2)  # a move that a mirror turns into its opposite
    _, _, mirrored = mirror(rgb, torch.zeros(64, 6), moves, torch.Generator().manual_seed(0))
    assert ((mirrored == 3).all(1) == flipped).all()


@pytest.mark.parametrize("space", ["continuous", "discrete"])
def test_chunked_policy_trains_acts_and_matches_onnx(space, tmp_path, eil_cli):
    demos = make_config("reach", episodes=3, image_size=32, action_space=space)
    data = collect(demos, tmp_path / "d.h5")
    cfg = BCTrainConfig(
        data=data, backbone="conv", epochs=1, batch_size=16, val_demos=1, chunk=4, use_state=True
    )
    meta = train_policy(cfg, tmp_path / "p")
    assert np.isfinite(meta["best_val"])
    fast = PolicyAgent.load(tmp_path / "p", runtime="onnx")
    slow = PolicyAgent.load(tmp_path / "p", runtime="torch")
    assert fast.config.chunk == 4
    with SimRobot("reach", action_space=slow.action_space, image_size=32) as robot:
        firsts = []
        for _ in range(2):  # the second episode begins as the first: reset forgets
            obs = robot.reset(seed=5)
            fast.reset()
            slow.reset()
            acts = []
            for _ in range(6):
                a_fast, _ = fast(obs)
                a_slow, _ = slow(obs)
                np.testing.assert_allclose(a_fast, a_slow, atol=1e-4)
                acts.append(a_slow)
                robot.act(a_slow)
                obs = robot.observe()
            assert len(slow.ensemble.pending) == 4
            firsts.append(acts[0])
        np.testing.assert_allclose(firsts[0], firsts[1], atol=1e-6)
    # evaluated by the CLI, and its chunk on the results page's row
    r = eil_cli("eval", "--task", "reach", "--policy", tmp_path / "p", "--episodes", "2",
                "--seeds", "1", "--videos", "0", "--out", tmp_path / "e")  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = eil_cli("results", tmp_path / "e")
    assert r.returncode == 0, r.stderr
    head = next(line for line in r.stdout.splitlines() if line.startswith("| evaluation |"))
    row = next(line for line in r.stdout.splitlines() if line.startswith("| `e` |"))
    cells = dict(zip(head.split("|"), row.split("|"), strict=True))
    assert cells[" chunk "].strip() == "4 (ensemble)"
    # acting on each chunk's first action alone: this step's prediction, never an average
    first = PolicyAgent.load(tmp_path / "p", runtime="torch", chunks="first")
    with SimRobot("reach", action_space=first.action_space, image_size=32) as robot:
        obs = robot.reset(seed=5)
        first.reset()
        for _ in range(3):
            out = first.model(torch.from_numpy(obs.rgb)[None], _state(first, obs))[0]
            now = out.view(4, -1)[0].detach().numpy()
            action, _ = first(obs)
            expected = now.argmax() if space == "discrete" else np.clip(now, -1, 1)
            np.testing.assert_allclose(action, expected, atol=1e-5)
            robot.act(action)
            obs = robot.observe()
    r = eil_cli("eval", "--task", "reach", "--policy", tmp_path / "p", "--episodes", "1",
                "--seeds", "1", "--chunks", "first", "--out", tmp_path / "f")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "f" / "report.json").read_text())["chunks"] == "first"
    with pytest.raises(EilError, match="--chunks must be one of ensemble, first, got 'frist'"):
        PolicyAgent.load(tmp_path / "p", chunks="frist")


def test_evaluation_and_deployment_begin_every_episode_afresh(tmp_path, monkeypatch):
    """An agent's memory of chunks (ChunkEnsemble) never runs on into the next episode:
    eval and deploy reset the agent as each episode begins, before its first action."""

    data = collect(make_config("reach", episodes=3, image_size=32), tmp_path / "d.h5")
    cfg = BCTrainConfig(data=data, backbone="conv", epochs=1, batch_size=16, chunk=3)
    train_policy(cfg, tmp_path / "p")
    calls = []
    act = PolicyAgent.__call__
    monkeypatch.setattr(PolicyAgent, "reset", lambda self: calls.append("reset"))
    monkeypatch.setattr(
        PolicyAgent, "__call__", lambda self, obs: (calls.append("act"), act(self, obs))[1]
    )
    run = EvalConfig(task="reach", policy=str(tmp_path / "p"), episodes=2, seeds=1)
    evaluate(run, tmp_path / "e")
    starts = [i for i, c in enumerate(calls) if c == "reset"]
    assert len(starts) == 2 and starts[0] == 0 and calls[starts[1] - 1] == "act"
    calls.clear()
    deploy(DeployConfig(policy=str(tmp_path / "p"), episodes=2, max_steps=3), tmp_path / "dep")
    assert calls == ["reset", "act", "act", "act"] * 2


def _state(agent, obs):
    state = torch.from_numpy(np.concatenate([obs.ee_pos, obs.ee_vel]).astype(np.float32))
    return (state[None] - agent.mean) / agent.std

"""Policies: the network and its losses, training (deterministic, resumable, exact update
budget, selections), the agent and its runtimes, `eil eval`, DDP, the move confusion script."""

import importlib.util
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from cli_runner import EIL_TORCHRUN, TORCHRUN_ENV

from eil import EilError
from eil.align.files import save_selection
from eil.data.dataset import Dataset
from eil.policy.agent import PolicyAgent, RandomAgent, check_fits
from eil.policy.model import PolicyConfig, PolicyNet
from eil.policy.train import BCTrainConfig, _optimizer, train_policy
from eil.robots.actions import ActionSpace
from eil.sim import SimRobot
from eil.stages.collect import collect, make_config
from eil.stages.evaluate import EvalConfig, evaluate


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("policy")
    return {
        "cont": collect(make_config("reach", episodes=3, image_size=32), root / "c.h5"),
        "disc": collect(
            make_config("reach", episodes=3, image_size=32, action_space="discrete"), root / "d.h5"
        ),
    }


def _cfg(path, **kw):
    base = {"data": path, "backbone": "conv", "epochs": 2, "batch_size": 16, "val_demos": 1}
    return BCTrainConfig(**(base | kw))


@pytest.mark.parametrize("space", ["continuous", "discrete"])
@pytest.mark.parametrize("use_state", [False, True])
def test_policy_outputs_and_gradients(space, use_state):
    torch.manual_seed(0)  # the same weights whichever tests ran before
    net = PolicyNet(
        PolicyConfig(backbone="conv", action_space=space, image_size=32, use_state=use_state)
    )
    rgb = torch.randint(0, 255, (5, 32, 32, 3), dtype=torch.uint8)
    out = net(rgb, torch.randn(5, 6))
    assert out.shape == ((5, 3) if space == "continuous" else (5, 6))
    cont = space == "continuous"
    target = torch.rand(5, 3) * 2 - 1 if cont else torch.randint(0, 6, (5,))
    net.loss(out, target).backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_huber_loss_matches_l2_on_small_errors_and_caps_large_ones():
    net = PolicyNet(PolicyConfig(backbone="conv", image_size=32))
    target = torch.zeros(4, 3)
    small, large = torch.full((4, 3), 0.5), torch.full((4, 3), 10.0)
    assert torch.allclose(net.loss(small, target, "huber"), net.loss(small, target, "l2"))
    assert net.loss(large, target, "huber") < net.loss(large, target, "l2") / 5
    large.requires_grad_(True)
    net.loss(large, target, "huber").backward()
    assert large.grad.abs().max() <= 2 / 4 + 1e-6  # linear pull: 2 * delta / batch


@pytest.mark.parametrize("kind", ["adam", "adamw-cosine"])
def test_policy_optimizers(kind):
    """adam: plain Adam at a constant rate (the paper's released code); adamw-cosine: AdamW
    with weight decay, the rate decayed to 0 over all updates."""
    model = torch.nn.Linear(2, 2)
    opt, sched = _optimizer(model, BCTrainConfig(data="d.h5", optimizer=kind, lr=1e-3), 10)
    rates = []
    for _ in range(10):
        opt.step()
        sched.step()
        rates.append(opt.param_groups[0]["lr"])
    if kind == "adam":
        assert type(opt) is torch.optim.Adam and rates == [1e-3] * 10
        assert opt.param_groups[0]["weight_decay"] == 0
    else:
        assert type(opt) is torch.optim.AdamW and opt.param_groups[0]["weight_decay"] > 0
        assert rates[4] == pytest.approx(0.5e-3) and rates[-1] == pytest.approx(0.0, abs=1e-12)


def test_resnet18_policy_forward():
    net = PolicyNet(PolicyConfig(backbone="resnet18", image_size=32))
    assert net(torch.zeros(2, 32, 32, 3, dtype=torch.uint8)).shape == (2, 3)


def test_training_is_deterministic_and_resumes(data, tmp_path):
    m1 = train_policy(_cfg(data["cont"]), tmp_path / "a")
    train_policy(_cfg(data["cont"]), tmp_path / "b")
    a = torch.load(tmp_path / "a" / "last.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "b" / "last.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    for name in ("best.pt", "last.pt", "config.json", "history.json", "metrics.json", "loss.png"):
        assert (tmp_path / "a" / name).exists()
    assert m1["epochs"] == 2 and m1["train_frames"] > 0

    # interrupted in its second epoch, then resumed: the same weights as uninterrupted
    def stop_in_epoch_two(epoch, batch, loss):
        if epoch == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_policy(_cfg(data["cont"]), tmp_path / "c", on_batch=stop_in_epoch_two)
    train_policy(_cfg(data["cont"]), tmp_path / "c", resume=True)
    c = torch.load(tmp_path / "c" / "last.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], c[k]) for k in a)


def test_steps_budget_is_the_exact_number_of_updates(data, tmp_path):
    m = train_policy(_cfg(data["cont"], steps=3, epochs=50), tmp_path / "s")
    per_epoch = -(-m["train_frames"] // 16)
    assert per_epoch > 3  # so the budget ends inside the first epoch
    assert m["steps"] == 3 and m["epochs"] == 1
    # a resume with a larger step budget trains on to exactly it
    more = 2 * per_epoch + 1
    r = train_policy(_cfg(data["cont"], steps=more, epochs=50), tmp_path / "s", resume=True)
    assert r["steps"] == more


def test_selection_trains_on_kept_frames_only(data, tmp_path):
    with Dataset(data["cont"]) as ds:
        keep = [~ds[i].extraneous for i in range(len(ds))]
    sel = save_selection(tmp_path / "s.npz", keep, data["cont"], "labels")
    m_all = train_policy(_cfg(data["cont"], epochs=1), tmp_path / "all")
    m_sel = train_policy(_cfg(data["cont"], epochs=1, selection=sel), tmp_path / "sel")
    assert m_sel["train_frames"] == sum(int(k.sum()) for k in keep[:2])
    assert m_sel["train_frames"] < m_all["train_frames"]
    # a selection of another dataset is refused
    with pytest.raises(EilError, match="another dataset"):
        train_policy(_cfg(data["disc"], selection=sel), tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_agent_refuses_mismatched_robots(data, tmp_path):
    train_policy(_cfg(data["cont"], epochs=1), tmp_path / "p")
    agent = PolicyAgent.load(tmp_path / "p")
    cont = ActionSpace("continuous", 0.05)
    check_fits(agent, SimRobot("reach", action_space=cont, image_size=32))  # fits
    with pytest.raises(EilError, match="continuous actions but the sim robot takes discrete"):
        check_fits(
            agent, SimRobot("reach", action_space=ActionSpace("discrete", 0.02), image_size=32)
        )
    with pytest.raises(EilError, match="expects 32 px images but the camera gives 84 px"):
        check_fits(agent, SimRobot("reach", action_space=cont, image_size=84))
    disc = RandomAgent(ActionSpace("discrete", 0.02), 32)
    with pytest.raises(EilError, match="discrete actions but the sim robot takes continuous"):
        check_fits(disc, SimRobot("reach", action_space=cont, image_size=32))


def test_agent_acts_in_the_robots_space(data, tmp_path, sim_robot):
    train_policy(_cfg(data["disc"], epochs=1), tmp_path / "p")
    agent = PolicyAgent.load(tmp_path / "p")

    with SimRobot("reach", action_space=agent.action_space, image_size=32) as robot:
        obs = robot.reset(seed=0)
        action, _ = agent(obs)
        assert isinstance(action, np.integer) and 0 <= action < 6
        robot.act(action)


@pytest.mark.parametrize("kind", ["cont", "disc"])
def test_onnx_runtime_matches_torch(data, tmp_path, kind):
    train_policy(_cfg(data[kind], epochs=1, use_state=True), tmp_path / "p")
    fast = PolicyAgent.load(tmp_path / "p", runtime="onnx")
    slow = PolicyAgent.load(tmp_path / "p", runtime="torch")
    assert (fast.runtime, slow.runtime) == ("onnx", "torch")
    assert PolicyAgent.load(tmp_path / "p").runtime == "onnx"  # auto on CPU
    assert fast.onnx.max_abs_diff <= 1e-4
    with SimRobot("reach", action_space=fast.action_space, image_size=32) as robot:
        obs = robot.reset(seed=3)
        for _ in range(4):
            a_fast, _ = fast(obs)
            a_slow, _ = slow(obs)
            if kind == "cont":
                np.testing.assert_allclose(a_fast, a_slow, atol=1e-4)
            else:
                assert a_fast == a_slow
            robot.act(a_slow)
            obs = robot.observe()
    with pytest.raises(EilError, match="--runtime must be one of"):
        PolicyAgent.load(tmp_path / "p", runtime="tensorrt")


def test_missing_and_corrupt_checkpoints(tmp_path):
    with pytest.raises(EilError, match="policy checkpoint not found"):
        PolicyAgent.load(tmp_path / "nothing")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(EilError, match="truncated or corrupt"):
        PolicyAgent.load(bad)


def test_eval_cli_report_and_errors(data, tmp_path, eil_cli):
    r = eil_cli(
        "train",
        "--data",
        data["cont"],
        "--backbone",
        "conv",
        "--epochs",
        "1",
        "--out",
        tmp_path / "p",
    )
    assert r.returncode == 0, r.stderr
    r = eil_cli(
        "eval",
        "--task",
        "reach",
        "--policy",
        tmp_path / "p",
        "--episodes",
        "2",
        "--seeds",
        "2",
        "--videos",
        "1",
        "--out",
        tmp_path / "e",
    )
    assert r.returncode == 0, r.stderr
    assert "| method | success (%) | min distance (cm) |" in r.stdout
    report = json.loads((tmp_path / "e" / "report.json").read_text())
    assert len(report["success_rate"]["per_seed"]) == 2 and len(report["per_episode"]) == 4
    assert report["success_at"] == "reached" and "success at the end (%)" in r.stdout
    ends = [e["success_final"] for e in report["per_episode"]]
    assert report["final_success_rate"]["per_seed"] == [
        float(ends[0] + ends[1]) / 2,
        float(ends[2] + ends[3]) / 2,
    ]
    assert report["max_steps"] == 60  # 1.2 x Reach's 50 steps
    # the report says what was evaluated: the policy's training options and data
    assert report["training"]["train_config"]["epochs"] == 1
    assert report["training"]["data"]["sha256"] and report["training"]["train_frames"] > 0
    assert (tmp_path / "e" / "rollout_00.mp4").stat().st_size > 0
    # a continuous policy on another task, and a corrupt checkpoint: clear errors, no run
    r = eil_cli(
        "eval",
        "--task",
        "push",
        "--policy",
        tmp_path / "p",
        "--episodes",
        "1",
        "--out",
        tmp_path / "x",
    )
    assert r.returncode == 2 and "trained on reach, not push" in r.stderr
    (tmp_path / "bad.pt").write_bytes(b"\x00" * 10)
    r = eil_cli("eval", "--policy", tmp_path / "bad.pt", "--episodes", "1", "--out", tmp_path / "y")
    assert r.returncode == 2 and "corrupt" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_eval_refuses_a_policy_filmed_by_another_camera(tmp_path):
    """Demos collected with a task file whose camera differs from the task's own: the
    policy never saw the images the sim would show it, so evaluation refuses to start."""

    task_file = tmp_path / "reach-closer.yaml"
    task_file.write_text("camera:\n  eye: [0.9, 0.0, 0.9]\n  fov_deg: 40\n")
    data = collect(make_config("reach", task_file, episodes=2, image_size=32), tmp_path / "c.h5")
    train_policy(_cfg(data, epochs=1), tmp_path / "p")
    cfg = EvalConfig(task="reach", policy=str(tmp_path / "p"), episodes=1, seeds=1, image_size=32)
    with pytest.raises(EilError, match="camera"):
        evaluate(cfg, tmp_path / "e")
    assert not (tmp_path / "e").exists()


def test_random_policy_eval(tmp_path, eil_cli):
    r = eil_cli(
        "eval",
        "--task",
        "stir",
        "--policy",
        "random",
        "--episodes",
        "2",
        "--seeds",
        "1",
        "--out",
        tmp_path / "r",
    )
    assert r.returncode == 0, r.stderr
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert "deviation" in report and report["success_rate"]["mean"] == 0.0


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs torchrun")
def test_ddp_two_cpu_processes(data, tmp_path):
    """Both trainers run unchanged under torchrun with 2 CPU processes (gloo)."""
    env, torchrun = {**os.environ, **TORCHRUN_ENV}, EIL_TORCHRUN
    r = subprocess.run(
        [
            *torchrun,
            "train",
            "--data",
            str(data["cont"]),
            "--backbone",
            "conv",
            "--epochs",
            "1",
            "--val-demos",
            "1",
            "--device",
            "cpu",
            "--out",
            str(tmp_path / "p"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads((tmp_path / "p" / "metrics.json").read_text())
    assert m["world_size"] == 2
    r = subprocess.run(
        [
            *torchrun,
            "embed",
            "train",
            "--data",
            str(data["cont"]),
            "--steps",
            "3",
            "--batch-videos",
            "2",
            "--frames",
            "6",
            "--val-demos",
            "1",
            "--device",
            "cpu",
            "--out",
            str(tmp_path / "e"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert m["world_size"] == 2 and Path(tmp_path / "e" / "encoder.pt").exists()


def test_move_confusion_counts_every_held_out_move(data, tmp_path):
    """scripts/move_confusion.py: every held-out frame lands in one cell of the confusion,
    and the wrong moves at a phase switch are some of the wrong moves."""

    path = Path(__file__).parent.parent / "scripts" / "move_confusion.py"
    spec = importlib.util.spec_from_file_location("move_confusion", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    train_policy(_cfg(data["disc"], epochs=1), tmp_path / "p")
    found = script.confusion(tmp_path / "p", data["disc"], val_demos=1)
    matrix = np.array(found["confusion (rows: expert, columns: policy)"])
    assert matrix.shape == (6, 6) and matrix.sum() == found["frames"] > 0
    assert found["wrong moves"] == matrix.sum() - np.trace(matrix)
    assert 0 <= found["wrong moves at a switch"] <= found["wrong moves"]
    assert found["frames at a switch"] <= found["frames"]

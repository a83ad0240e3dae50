import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from eil import EilError  # noqa: E402
from eil.align.uva import PAPER_UVA  # noqa: E402
from eil.policy.agent import PolicyAgent, RandomAgent, check_fits  # noqa: E402
from eil.policy.model import PolicyConfig, PolicyNet  # noqa: E402
from eil.policy.train import BCTrainConfig, _optimizer, train_policy  # noqa: E402
from eil.robots.actions import ActionSpace  # noqa: E402
from eil.stages.collect import collect, make_config  # noqa: E402
from eil.stages.profile import load_profile  # noqa: E402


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


def test_profile_task_overrides():
    from eil.stages.profile import Profile

    p = Profile(
        name="x",
        embed={"aux": "hindsight", "steps": 5},
        tasks={"reach": {"embed": {"aux": "remaining"}}},
    )
    reach, stir = p.for_task("reach").embed, p.for_task("stir").embed
    assert (reach.aux, reach.steps, stir.aux, stir.steps) == ("remaining", 5, "hindsight", 5)
    with pytest.raises(Exception, match="embedd"):
        Profile(name="x", tasks={"reach": {"embedd": {}}})
    with pytest.raises(Exception, match="unknown task"):
        Profile(name="x", tasks={"reech": {"embed": {}}})
    with pytest.raises(Exception, match="steps"):  # each section typed when it is read
        Profile(name="x", embed={"steps": "many"})
    with pytest.raises(Exception, match="gap_ratio"):
        Profile(name="x", align={"gap_ratio": -1})
    with pytest.raises(EilError, match=r"tasks.stir: unknown key 'embed.stepz'"):  # every task's
        Profile(name="x", tasks={"stir": {"embed": {"stepz": 5}}})
    # a run's pipeline.json from before an option was retired: dropped at its one value
    from eil.stages.profile import stored_profile

    old = {**Profile(name="x").model_dump(mode="json")}
    old["policy"] = {**old["policy"], "weight_decay": 1e-4}
    assert stored_profile(old, "pipeline.json") == Profile(name="x")
    old["policy"]["weight_decay"] = 0.1
    with pytest.raises(EilError, match="weight_decay 0.1 is no longer an option"):
        stored_profile(old, "pipeline.json")
    # and from before an option was added: the value it ran with then, not today's default
    old["policy"]["weight_decay"] = 1e-4
    del old["embed"]["action_norm"]
    assert stored_profile(old, "pipeline.json").embed.action_norm == "unit"
    assert Profile(name="x").embed.action_norm == "step"
    assert Profile(name="x").temporal is None  # no temporal head unless a profile asks
    assert (
        Profile(name="x", tasks={"push": {"temporal": {"hidden": 8}}})
        .for_task("push")
        .temporal.hidden
        == 8
    )
    from eil.embed.temporal import TemporalConfig

    # settings per action space (eil run --action-space), then per task
    p = Profile(
        name="x",
        spaces={"discrete": {"policy": {"use_state": True, "steps": 7}}},
        tasks={"push": {"policy": {"steps": 9}}},
    )
    assert not p.for_task("reach").policy.use_state
    d = p.with_action_space("discrete")
    assert d.for_task("reach").collect.action_space == "discrete"
    assert (d.for_task("reach").policy.use_state, d.for_task("reach").policy.steps) == (True, 7)
    assert d.for_task("push").policy.steps == 9  # the task's setting wins
    with pytest.raises(EilError, match=r"discrete actions, tasks.reach: unknown key 'policy.x'"):
        Profile(name="x", spaces={"discrete": {"policy": {"x": 1}}})
    for name in ("quick", "paper", "tiny"):  # every shipped profile resolves for every task
        for task in ("reach", "push", "stir"):
            prof = load_profile(name).for_task(task)
            if prof.temporal is not None:  # its temporal stage's settings are valid
                TemporalConfig(**prof.temporal.model_dump(), encoder=".", data=".")


def test_the_paper_profile_is_the_papers_uva_and_bc():
    """Where the paper (UVA, section 3.2.3) and its released code (BC) are explicit, the
    paper profile is literal, on every task and in both action spaces."""
    for kind in ("continuous", "discrete"):
        for task in ("reach", "push", "stir"):
            prof = load_profile("paper").with_action_space(kind).for_task(task)
            assert prof.align == PAPER_UVA, (task, prof.align)
            assert (prof.embed.aux, prof.temporal) == ("none", None), task
            p = prof.policy
            assert (p.optimizer, p.lr, p.batch_size, p.epochs, p.steps) == (
                "adam",
                3e-4,
                10,
                200,
                None,
            ), (task, p)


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
    from eil.align.files import save_selection
    from eil.data.dataset import Dataset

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
    from eil.sim import SimRobot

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
    from eil.sim import SimRobot

    with SimRobot("reach", action_space=agent.action_space, image_size=32) as robot:
        obs = robot.reset(seed=0)
        action, _ = agent(obs)
        assert isinstance(action, np.integer) and 0 <= action < 6
        robot.act(action)


@pytest.mark.parametrize("kind", ["cont", "disc"])
def test_onnx_runtime_matches_torch(data, tmp_path, kind):
    from eil.sim import SimRobot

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
    from eil.stages.evaluate import EvalConfig, evaluate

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


@pytest.mark.parametrize(
    "stage, settings, message",
    [
        ("policy", {"stepz": 5}, "stepz"),
        ("align", {"lookahed": 20}, "lookahed"),
        ("temporal", {"target": "speed"}, "target"),
        ("eval", {"episodes": 0}, "episodes"),
    ],
)
def test_pipeline_refuses_bad_settings_before_any_stage(
    tmp_path, stage, settings, message, eil_cli
):
    """A profile's bad setting for a late stage fails at once, naming it, before the data
    are collected (not after the stages before it have run for minutes)."""
    import yaml

    from eil.config import CONFIG_DIR

    raw = yaml.safe_load((CONFIG_DIR / "profiles" / "tiny.yaml").read_text())
    raw["tasks"] = {"reach": {stage: settings}}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    r = eil_cli("run", "--task", "reach", "--profile", path, "--out", tmp_path / "run")
    assert r.returncode == 2, r.stderr[-2000:]
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "run" / "data").exists()


def _check_results_page(run, tmp_path, eil_cli, results):
    """`eil results`: the page has our numbers from results.json beside the paper's, and the
    README's marked block gets the summary; a README without the block is refused."""
    readme = tmp_path / "README.md"
    readme.write_text(
        "intro\n<!-- results: generated by eil results -->\nold\n<!-- results: end -->\nrest\n"
    )
    page = run.parent / "results.md"  # beside the run: the figure's link is run/align/...
    r = eil_cli("results", run, "--out", page, "--readme", readme)
    assert r.returncode == 0, r.stderr[-2000:]
    text = page.read_text()
    eil = results["methods"]["EIL"]["success_rate"]
    ours = f"{100 * eil['mean']:.1f} ± {100 * eil['std']:.1f}"
    assert f"| EIL | {ours} | 85 ± 3 |" in text, text
    assert "Generated by `eil results" in text and "differs from the paper" in text
    assert "conv net, not the paper's ResNet-18" in text  # the tiny profile's backbones
    assert "](run/align/alignment.png)" in text  # the figure, linked from the page's folder
    quality = results["alignment_quality"]
    assert f"| {100 * quality['supported_kept']:.1f} % | {quality['stability']:.2f} |" in text
    # the two encoders and two sets of UVA options chosen between, each pair a row
    assert "Encoders and UVA options chosen between without labels" in text
    assert text.count("(chosen) |") == 1 and text.count("; normalize demo") == 2, text
    assert text.count("TCC + hindsight (1, linear), action length kept; ") == 2, text
    assert text.count("action length kept, GRU (contact); ") == 2, text
    assert "the best of 2 candidates by the label-free score and the agreement" in text
    summary = readme.read_text()
    assert "old" not in summary and "intro" in summary and "rest" in summary
    assert "| reach (tiny) | " in summary and "(85)" in summary
    readme.write_text("no block\n")
    r = eil_cli("results", run, "--readme", readme)
    assert r.returncode == 2 and "no block to update" in r.stderr
    # two runs: every alignment in one table, label metrics beside the label-free figures
    r = eil_cli("results", run, run)
    assert r.returncode == 0 and "## Every alignment" in r.stdout, r.stderr[-2000:]
    row = next(line for line in r.stdout.splitlines() if line.startswith("| `run` | reach |"))
    overall = json.loads((run / "align/report.json").read_text())["metrics"]["overall"]
    assert f"| {100 * overall['task_kept']:.1f} % |" in row and "(chosen)" in row, row
    # eil eval folders beside the run: one row each saying what its policy was trained on
    r = eil_cli("results", run, run / "eval" / "oracle", run / "eval" / "eil")
    assert r.returncode == 0, r.stderr[-2000:]
    oracle = results["methods"]["Oracle"]["success_rate"]
    row = next(line for line in r.stdout.splitlines() if line.startswith("| `oracle` |"))
    assert "| reach | continuous | 2 × 2 | `perfect.h5`" in row and "| none |" in row, row
    assert f"| {100 * oracle['mean']:.1f} ± {100 * oracle['std']:.1f} | 100 ± 0 |" in row, row
    assert "kept by" not in row, row
    row = next(line for line in r.stdout.splitlines() if line.startswith("| `eil` |"))
    assert "frames kept by `selection.npz` |" in row, row
    # an eil deploy folder: its trials' success beside the paper's Table 4 (the real arm)
    deployed = tmp_path / "deployed"
    r = eil_cli("deploy", "--robot", "sim", "--policy", run / "policies" / "eil", "--episodes",
                "2", "--max-steps", "5", "--out", deployed)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads((deployed / "report.json").read_text())
    r = eil_cli("results", run, deployed)
    assert r.returncode == 0 and "## Deployments" in r.stdout, r.stderr[-2000:]
    row = next(line for line in r.stdout.splitlines() if line.startswith("| `deployed` |"))
    rate = f"{100 * report['success_rate']:.0f}"
    assert "| reach | sim | sim | continuous | `extraneous.h5`" in row, row
    assert f"kept by `selection.npz` | 2 | {rate} | 80 ± 9 |" in row, row


def test_pipeline_end_to_end_tiny(tiny_run, tmp_path, eil_cli):
    """Every stage on the tiny profile: artifacts, the table, and reuse on rerun."""
    out = tiny_run
    for rel in [
        "data/extraneous.h5",
        "data/perfect.h5",
        "data/heldout.h5",
        "embed/encoder.pt",
        "temporal/temporal.pt",
        "embeddings.npz",
        "embed-c1/encoder.pt",
        "embeddings-c1.npz",
        "align/selection.npz",
        "align/report.json",
        "align/alignment.png",
        "policies/eil/best.pt",
        "policies/bc/best.pt",
        "policies/oracle/best.pt",
        "eval/eil/report.json",
        "eval/bc/report.json",
        "eval/oracle/report.json",
        "eval/random/report.json",
        "results.md",
        "results.json",
    ]:
        assert (out / rel).exists(), rel
    table = (out / "results.md").read_text()
    for row in ("| Random |", "| BC |", "| EIL |", "| Oracle |"):
        assert row in table
    results = json.loads((out / "results.json").read_text())
    assert set(results["methods"]) == {"Random", "BC", "EIL", "Oracle"}
    assert all("final_success_rate" in m for m in results["methods"].values())  # Reach
    assert "success at the end (%)" in table
    assert not (out / "temporal-c1").exists()  # its second encoder has no temporal head
    # the tiny profile's two encoders with each of its two sets of UVA options, scored
    # without labels, the best pair kept
    report = json.loads((out / "align/report.json").read_text())
    tried = report["candidates"]
    assert [(c["encoder"], c["options"]["normalize"]) for c in tried] == [
        (0, "none"),
        (0, "demo"),
        (1, "none"),
        (1, "demo"),
    ]
    best = max(tried, key=lambda c: c["score"] + c["agreement"])  # the first of equal ones
    assert report["options"] == best["options"] and "metrics" in best, tried
    assert report["encoder_candidate"] == best["encoder"]
    suffix = "-c1" if best["encoder"] else ""
    assert report["embeddings"] == str(out / f"embeddings{suffix}.npz")
    # EIL trained on what UVA kept, BC on everything
    eil = json.loads((out / "policies/eil/metrics.json").read_text())["train_frames"]
    bc = json.loads((out / "policies/bc/metrics.json").read_text())["train_frames"]
    assert eil <= bc
    _check_results_page(out, tmp_path, eil_cli, results)
    r = eil_cli("run", "--task", "reach", "--profile", "tiny", "--out", out)
    assert r.returncode == 0 and r.stdout.count("reusing") >= 10
    r = eil_cli("run", "--task", "push", "--profile", "tiny", "--out", out)
    assert r.returncode == 2 and "another task or profile" in r.stderr
    # a rerun that adds the TCN row trains its encoder, selection and policy, reusing the rest
    methods = "random,bc,eil,oracle,tcn"
    r = eil_cli("run", "--task", "reach", "--profile", "tiny", "--methods", methods, "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "[embed-tcn train] done" in r.stdout and "[train eil] reusing" in r.stdout
    assert json.loads((out / "embed-tcn" / "config.json").read_text())["loss"] == "tcn"
    tcn = json.loads((out / "policies/tcn/config.json").read_text())
    assert tcn["selection"].endswith("align-tcn/selection.npz"), tcn
    results = json.loads((out / "results.json").read_text())
    assert set(results["methods"]) == {"Random", "BC", "EIL", "Oracle", "TCN"}
    assert "| TCN |" in (out / "results.md").read_text()
    # and the RL and RIL-Co rows: SB3 in the sim, evaluated as the others
    more = f"{methods},rl,rilco"
    r = eil_cli("run", "--task", "reach", "--profile", "tiny", "--methods", more, "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("rl", "rilco"):
        assert f"[train {name}] done" in r.stdout and f"[eval {name}] done" in r.stdout, r.stdout
        assert (out / f"policies/{name}/returns.png").is_file()
    results = json.loads((out / "results.json").read_text())
    assert {"RL", "RIL-Co"} <= set(results["methods"])
    assert "| RL |" in (out / "results.md").read_text()
    # the results page shows how their returns went over training
    r = eil_cli("results", out, "--out", tmp_path / "page.md")
    page = (tmp_path / "page.md").read_text()
    for name in ("rl", "rilco"):
        assert f"![{name}: episode returns over training](" in page, page
    r = eil_cli("run", "--task", "reach", "--profile", "tiny", "--methods", "bc,sac", "--out", out)
    assert r.returncode == 2 and "--methods: unknown 'sac'" in r.stderr, r.stderr


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs torchrun")
def test_ddp_two_cpu_processes(data, tmp_path):
    """Both trainers run unchanged under torchrun with 2 CPU processes (gloo)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    torchrun = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node",
        "2",
        "--master_port",
        "29517",
        "-m",
        "eil.cli",
    ]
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
    import importlib.util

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

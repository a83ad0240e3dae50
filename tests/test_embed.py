import shutil

import h5py
import numpy as np
import pytest
import torch

from eil import EilError
from eil.embed.data import load_demos
from eil.embed.encode import encode, save_embeddings
from eil.embed.encoders import Embedder, EncoderConfig
from eil.embed.head import TemporalHead, encode_temporal, load_blob
from eil.embed.temporal import TemporalConfig, train_temporal
from eil.embed.train import EmbedTrainConfig, Trainer, train
from eil.stages.collect import collect, make_config


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("embed")
    paths = {}
    for name, kw in {
        "cont": {"task": "reach"},
        "disc": {"task": "reach", "action_space": "discrete"},
        "big": {"task": "reach", "image_size": 48},
    }.items():
        cfg = make_config(kw.pop("task"), episodes=4, image_size=kw.pop("image_size", 32), **kw)
        paths[name] = collect(cfg, root / f"{name}.h5")
    return paths


def _cfg(path, **kw):
    base = {
        "data": path,
        "val_demos": 2,
        "steps": 6,
        "batch_videos": 2,
        "frames": 6,
        "eval_every": 3,
        "checkpoint_every": 3,
    }
    return EmbedTrainConfig(**(base | kw))


@pytest.mark.parametrize("inputs", ["image", "image-action", "image-action-state"])
@pytest.mark.parametrize("space", ["continuous", "discrete"])
def test_gradients_reach_every_branch(inputs, space):
    torch.manual_seed(0)  # the same weights whichever tests ran before
    cfg = EncoderConfig(inputs=inputs, action_space=space, image_size=32)
    model = Embedder(cfg)
    n = 5
    rgb = torch.randint(0, 255, (n, 32, 32, 3), dtype=torch.uint8)
    actions = torch.randn(n, 3) if space == "continuous" else torch.randint(0, 6, (n,))
    model(rgb, actions, torch.randn(n, 6)).pow(2).sum().backward()
    branches = {"image": model.image, "head": model.head}
    if cfg.uses_action:
        branches["action"] = model.action
    if cfg.uses_state:
        branches["state"] = model.state
    for name, module in branches.items():
        grads = [p.grad for p in module.parameters()]
        assert all(g is not None for g in grads), name
        assert sum(float(g.abs().sum()) for g in grads) > 0, name
    assert not hasattr(model, "action") or cfg.uses_action


def test_action_branch_changes_embeddings():
    torch.manual_seed(0)
    model = Embedder(EncoderConfig(inputs="image-action", image_size=32)).eval()
    rgb = torch.randint(0, 255, (1, 32, 32, 3), dtype=torch.uint8).repeat(2, 1, 1, 1)
    actions = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    e = model(rgb, actions)
    assert not torch.allclose(e[0], e[1])


def test_action_norm_step_keeps_the_length_unit_does_not():
    rgb = torch.randint(0, 255, (1, 32, 32, 3), dtype=torch.uint8).repeat(2, 1, 1, 1)
    long_and_short = torch.tensor([[0.9, 0.0, 0.0], [0.09, 0.0, 0.0]])  # one way, 10x apart
    embs = {}
    for norm in ("unit", "step"):
        torch.manual_seed(0)
        cfg = EncoderConfig(inputs="image-action", image_size=32, action_norm=norm)
        embs[norm] = Embedder(cfg).eval()(rgb, long_and_short)
    assert torch.allclose(embs["unit"][0], embs["unit"][1])
    assert not torch.allclose(embs["step"][0], embs["step"][1])


def test_training_is_deterministic_and_resumable(data, tmp_path):
    m1 = train(_cfg(data["cont"]), tmp_path / "a")
    train(_cfg(data["cont"]), tmp_path / "b")
    a = torch.load(tmp_path / "a" / "encoder.pt", weights_only=True)
    b = torch.load(tmp_path / "b" / "encoder.pt", weights_only=True)
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert m1["steps"] == 6 and set(m1["val"]) >= {"cycle_consistency", "kendall_tau"}
    for name in ("config.json", "metrics.json", "log.txt", "loss.png", "checkpoint_000003.pt"):
        assert (tmp_path / "a" / name).exists(), name
    # resume a 3-step run to 6 steps: the same weights as the straight 6-step run
    train(_cfg(data["cont"], steps=3), tmp_path / "c")
    train(_cfg(data["cont"], steps=6), tmp_path / "c", resume=True)
    c = torch.load(tmp_path / "c" / "encoder.pt", weights_only=True)
    for k in a["model"]:
        assert torch.equal(a["model"][k], c["model"][k]), k


def test_augment_changes_training_frames_only_and_resumes_alike(data, tmp_path):
    """--augment crops and recolours what a training batch embeds, never what validation
    embeds; an augmented run resumed half-way ends where a straight one does."""
    for augment in (False, True):
        trainer = Trainer(_cfg(data["cont"], augment=augment), None)
        demo = trainer.train[0]
        parts = [(demo, torch.arange(len(demo)))]
        with torch.no_grad():
            seen = trainer._frames(parts, trainer.model, train=True)[0]
            plain = trainer._frames(parts, trainer.model)[0]
        assert torch.equal(seen, plain) != augment
    train(_cfg(data["cont"], augment=True), tmp_path / "a")
    train(_cfg(data["cont"], augment=True, steps=3), tmp_path / "c")
    train(_cfg(data["cont"], augment=True, steps=6), tmp_path / "c", resume=True)
    a = torch.load(tmp_path / "a" / "encoder.pt", weights_only=True)["model"]
    c = torch.load(tmp_path / "c" / "encoder.pt", weights_only=True)["model"]
    for k in a:
        assert torch.equal(a[k], c[k]), k


@pytest.mark.parametrize(
    "aux,readout",
    [
        ("progress", "linear"),
        ("hindsight", "linear"),
        ("remaining", "linear"),
        ("hindsight", "embedding"),
        ("contact", "linear"),
    ],
)
def test_auxiliary_heads_train_resume_and_change_the_encoder(data, tmp_path, aux, readout):
    plain = train(_cfg(data["cont"]), tmp_path / "plain")
    kw = {"aux": aux, "aux_weight": 10.0, "aux_readout": readout}
    m = train(_cfg(data["cont"], **kw), tmp_path / "aux")
    assert np.isfinite(m["final_loss"]) and m["final_loss"] != plain["final_loss"]
    a = torch.load(tmp_path / "aux" / "encoder.pt", weights_only=True)
    if readout == "linear":
        width = {"hindsight": 3, "contact": 5}.get(aux, 1)
        assert a["aux_head"]["weight"].shape == (width, 32)
    else:  # read from the embedding itself: nothing learned outside the encoder
        assert a["aux_head"] == {}
    train(_cfg(data["cont"], **kw, steps=3), tmp_path / "r")
    train(_cfg(data["cont"], **kw), tmp_path / "r", resume=True)
    r = torch.load(tmp_path / "r" / "encoder.pt", weights_only=True)
    for k in a["model"]:
        assert torch.equal(a["model"][k], r["model"][k]), k


def test_embedding_readout_needs_room_for_the_auxiliary(data, tmp_path):
    cfg = _cfg(data["cont"], aux="hindsight", aux_readout="embedding", embed_dim=3)
    with pytest.raises(EilError, match="embed_dim > 3"):
        train(cfg, tmp_path / "x")


def test_embedding_readout_puts_the_auxiliary_in_the_first_dimensions(data, tmp_path):
    """With ``aux_readout: embedding`` the hindsight target is regressed by the embedding's
    first three dimensions themselves: training brings them closer to it."""

    kw = {"aux": "hindsight", "aux_weight": 100.0, "aux_readout": "embedding", "lr": 1e-3}
    errors = []
    for steps in (1, 120):
        train(_cfg(data["cont"], **kw, steps=steps), tmp_path / f"s{steps}")
        embs = encode(tmp_path / f"s{steps}", data["cont"])
        demos = load_demos(data["cont"], True)
        err = [
            np.mean((e[:, :3] - (d.states[-1, :3] - d.states[:, :3]).numpy() / 0.1) ** 2)
            for e, d in zip(embs, demos, strict=True)
        ]
        errors.append(float(np.mean(err)))
    assert errors[1] < 0.7 * errors[0], errors


def test_tcn_and_resnet_train(data, tmp_path):
    m = train(_cfg(data["cont"], loss="tcn", steps=2), tmp_path / "tcn")
    assert np.isfinite(m["final_loss"])
    m = train(_cfg(data["cont"], backbone="resnet18", steps=1, frames=4), tmp_path / "rn")
    assert np.isfinite(m["final_loss"])


def test_encode_shapes_and_file(data, tmp_path):
    train(_cfg(data["cont"]), tmp_path / "run")
    embs = encode(tmp_path / "run", data["cont"])
    with h5py.File(data["cont"]) as f:
        lengths = [f[f"data/demo_{i}/actions"].shape[0] for i in range(4)]
    assert [e.shape for e in embs] == [(t, 32) for t in lengths]
    assert all(e.dtype == np.float32 for e in embs)
    out = save_embeddings(tmp_path / "e.npz", embs, data["cont"], "run")
    z = np.load(out)
    assert len(str(z["dataset_sha256"])) == 64 and z["demo_3"].shape == embs[3].shape


def test_encode_refuses_mismatches(data, tmp_path):
    train(_cfg(data["disc"]), tmp_path / "disc")
    with pytest.raises(EilError, match="continuous actions, but the encoder"):
        encode(tmp_path / "disc", data["cont"])
    train(_cfg(data["cont"]), tmp_path / "cont")
    with pytest.raises(EilError, match="images are 48 px"):
        encode(tmp_path / "cont", data["big"])
    with pytest.raises(EilError, match="not found"):
        encode(tmp_path / "nowhere", data["cont"])
    blob = (tmp_path / "cont" / "encoder.pt").read_bytes()
    (tmp_path / "trunc.pt").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(EilError, match="truncated or corrupt"):
        encode(tmp_path / "trunc.pt", data["cont"])


def test_image_action_needs_actions(data, tmp_path):
    bare = tmp_path / "bare.h5"
    shutil.copy(data["cont"], bare)
    with h5py.File(bare, "a") as f:
        del f["data/demo_1/actions"]
    # every eil dataset records actions: one without them is refused when opened, whatever
    # the encoder's inputs
    for inputs in ("image-action", "image"):
        with pytest.raises(EilError, match="demo_1 has no actions"):
            train(_cfg(bare, inputs=inputs), tmp_path / "r")
        assert not (tmp_path / "r").exists()


def test_cli_errors_are_one_line(data, tmp_path, eil_cli):
    r = eil_cli(
        "embed",
        "encode",
        "--encoder",
        str(tmp_path / "none"),
        "--data",
        str(data["cont"]),
        "--out",
        str(tmp_path / "e.npz"),
    )
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1
    assert "not found" in r.stderr and not (tmp_path / "e.npz").exists()
    r = eil_cli(
        "embed",
        "train",
        "--data",
        str(data["cont"]),
        "--inputs",
        "pixels",
        "--out",
        str(tmp_path / "x"),
    )
    assert r.returncode != 0 and "inputs" in r.stderr.strip().splitlines()[-1]
    r = eil_cli(
        "embed",
        "train",
        "--data",
        str(data["cont"]),
        "--steps",
        "2",
        "--frames",
        "6",
        "--batch-videos",
        "2",
        "--val-demos",
        "2",
        "--out",
        str(tmp_path / "ok"),
    )
    assert r.returncode == 0, r.stderr
    r = eil_cli(
        "embed",
        "encode",
        "--encoder",
        str(tmp_path / "ok"),
        "--data",
        str(data["cont"]),
        "--out",
        str(tmp_path / "e.npz"),
    )
    assert r.returncode == 0 and (tmp_path / "e.npz").exists()


# ---- temporal head (eil/embed/temporal.py) ------------------------------------------------


def test_temporal_head_is_causal():
    torch.manual_seed(0)
    head = TemporalHead(4, 8, 2)
    x = torch.randn(1, 10, 4)
    later = x.clone()
    later[:, 6:] += 1.0
    with torch.no_grad():
        a, b = head(x), head(later)
    assert torch.equal(a[:, :6], b[:, :6])  # a frame's output sees only it and the past
    assert not torch.allclose(a[:, 6:], b[:, 6:])


def test_temporal_head_fits_its_target_and_is_an_encoder(data, tmp_path, eil_cli):
    """Fitted on a dataset, the head regresses its target far better than the target's own
    spread; its run encodes datasets and aligns them like a frame encoder's."""

    train(_cfg(data["cont"]), tmp_path / "enc")
    cfg = TemporalConfig(
        encoder=tmp_path / "enc", data=data["cont"], val_data=data["cont"], steps=300, hidden=32
    )
    m = train_temporal(cfg, tmp_path / "tmp")
    assert len(m["rmse"]) == 5 and all(np.isfinite(m["rmse"]))
    assert np.mean(m["rmse"]) < 0.5 * np.mean(m["target_std"]), m
    assert np.allclose(m["val_rmse"], m["rmse"], atol=1e-5)  # the same demos
    for name in ("temporal.pt", "metrics.json", "config.json", "loss.png", "fit.png"):
        assert (tmp_path / "tmp" / name).is_file(), name
    embs = encode(tmp_path / "tmp", data["cont"])
    frames = encode(tmp_path / "enc", data["cont"])
    assert [e.shape for e in embs] == [(len(f), 5) for f in frames]
    again = encode_temporal(load_blob(tmp_path / "tmp" / "temporal.pt"), data["cont"], frames)
    assert all(np.array_equal(a, b) for a, b in zip(embs, again, strict=True))
    r = eil_cli(
        "align",
        "--data",
        data["cont"],
        "--encoder",
        tmp_path / "tmp",
        "--out",
        tmp_path / "al",
        "--stop-ratio",
        "0",
    )
    assert r.returncode == 0, r.stderr
    assert np.load(tmp_path / "al" / "selection.npz")["demo_0"].shape == (len(frames[0]),)


def test_temporal_head_on_state_alone_and_its_errors(data, tmp_path, eil_cli):
    train(_cfg(data["cont"]), tmp_path / "enc")
    cfg = TemporalConfig(
        encoder=tmp_path / "enc", data=data["cont"], inputs="state", target="remaining", steps=5
    )
    train_temporal(cfg, tmp_path / "st")
    assert [e.shape[1] for e in encode(tmp_path / "st", data["cont"])] == [1] * 4
    with pytest.raises(EilError, match="is a temporal run"):
        train_temporal(cfg.model_copy(update={"encoder": tmp_path / "st"}), tmp_path / "x")
    with pytest.raises(EilError, match="discrete actions, but the encoder"):
        train_temporal(cfg.model_copy(update={"data": data["disc"]}), tmp_path / "x")
    with pytest.raises(EilError, match="no such file"):
        train_temporal(cfg.model_copy(update={"val_data": tmp_path / "no.h5"}), tmp_path / "x")
    assert not (tmp_path / "x").exists()  # refused before any folder is made
    with pytest.raises(EilError, match="discrete actions, but the encoder"):
        encode(tmp_path / "st", data["disc"])
    r = eil_cli(
        "embed",
        "temporal",
        "--encoder",
        tmp_path / "enc",
        "--data",
        data["cont"],
        "--target",
        "speed",
        "--out",
        tmp_path / "y",
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "target" in r.stderr and not (tmp_path / "y").exists()


def _magnitude_videos(path, demos=12, t=20, size=16, seed=0, jitter=0.0):
    """Videos whose frames are all one image and whose actions all point one way (a fixed
    direction per video): only the action's length, shrinking over each video as a
    proportional expert's does, tells how far along a frame is; ``jitter``: each length
    also scaled by exp(jitter x a standard normal draw), a noisy cue frame by frame."""
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        f.attrs.update(
            eil_format="eil-dataset/1", eil_version="test", task="reach", robot="sim",
            action_space="continuous", step_m=0.05, image_size=size, n_episodes=demos,
        )  # fmt: skip
        data = f.create_group("data")
        frame = rng.integers(0, 255, (1, size, size, 3), dtype=np.uint8)  # one for all
        for i in range(demos):
            g = data.create_group(f"demo_{i}")
            obs = g.create_group("obs")
            obs.create_dataset("rgb", data=np.repeat(frame, t, axis=0))
            for key, width in (("ee_pos", 3), ("ee_vel", 3), ("joint_pos", 7)):
                obs.create_dataset(key, data=np.zeros((t, width), np.float32))
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            length = np.linspace(1.0, 0.05, t) * rng.uniform(0.8, 1.2)
            if jitter:
                length = length * np.exp(jitter * rng.normal(size=t))
            g.create_dataset("actions", data=(length[:, None] * direction).astype(np.float32))
            g.attrs["success"] = True
    return path


def test_tcc_learns_progress_from_the_action_length_only_with_action_norm_step(tmp_path):
    data = _magnitude_videos(tmp_path / "m.h5")
    tau = {}
    for norm in ("unit", "step"):
        cfg = _cfg(data, inputs="image-action", action_norm=norm, lr=3e-3, val_demos=4)
        more = {"steps": 600, "batch_videos": 4, "frames": 10, "eval_every": 600}
        cfg = cfg.model_copy(update={**more, "checkpoint_every": 600})
        tau[norm] = train(cfg, tmp_path / norm)["val"]["kendall_tau"]
    # unit vectors all alike: every frame of a video embeds the same (no order at all); with
    # the length kept, after 600 steps tau 0.35 / 0.95 / 0.69 for training seeds 0 / 1 / 2
    # (measured on 2026-12-19's machine, where 300 steps of seed 0 gave only 0.12)
    assert tau["step"] > 0.2 and abs(tau["unit"]) < 0.1, tau


@pytest.mark.slow  # six trainings, 30-40 s: a measurement behind a default, not a check
def test_tcc_orders_a_noisy_cue_better_in_the_default_8_x_32_batches_than_in_4_x_20(tmp_path):
    """eil's default TCC batches (8 videos x 32 frames) against the 4 x 20 of before, at the
    same number of updates: where each frame's cue to progress is noisy, the soft nearest
    neighbours over more frames of more videos average the noise out."""
    data = _magnitude_videos(tmp_path / "m.h5", demos=16, t=40, jitter=0.3)
    default = EmbedTrainConfig(data=data)
    assert (default.batch_videos, default.frames) == (8, 32)
    tau = {}
    for batch in ((4, 20), (8, 32)):
        for seed in (0, 1, 2):
            cfg = _cfg(data, inputs="image-action", val_demos=4, seed=seed)
            more = {"steps": 300, "batch_videos": batch[0], "frames": batch[1]}
            cfg = cfg.model_copy(update={**more, "eval_every": 300, "checkpoint_every": 300})
            tau[batch, seed] = train(cfg, tmp_path / f"{batch}-{seed}")["val"]["kendall_tau"]
    mean = {b: np.mean([tau[b, s] for s in (0, 1, 2)]) for b in ((4, 20), (8, 32))}
    # held-out tau, training seeds 0 / 1 / 2: 4 x 20 0.13 / 0.21 / 0.25, 8 x 32 0.30 / 0.62 /
    # 0.45 (2026-12-25's machine); at 200 updates seed 0 still had 4 x 20 ahead (0.37 / 0.34)
    assert mean[8, 32] > mean[4, 20] + 0.1, tau

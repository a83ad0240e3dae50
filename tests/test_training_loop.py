"""The one training loop (eil.training): when it validates and checkpoints, the temporal
head's resume and data-parallel runs through it, and stored configs of removed options."""

import json
import os
import subprocess

import pytest
import torch
from cli_runner import EIL_TORCHRUN, TORCHRUN_ENV

from eil import EilError
from eil.embed import temporal
from eil.embed.temporal import TemporalConfig, train_temporal
from eil.embed.train import EmbedTrainConfig, train
from eil.stages.collect import collect, make_config
from eil.training import LoopConfig


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("loop")
    demos = collect(make_config("reach", episodes=4, image_size=32), root / "cont.h5")
    cfg = EmbedTrainConfig(data=demos, val_demos=1, steps=2, batch_videos=2, frames=6)
    train(cfg, root / "enc")
    return {"demos": demos, "encoder": root / "enc"}


def test_loop_schedule():
    loop = LoopConfig(what="x", steps=10, eval_every=4, checkpoint_every=3)
    assert [s for s in range(1, 11) if loop.validation_due(s, False)] == [4, 8, 10]
    assert loop.validation_due(5, True)  # an epoch's end
    assert [s for s in range(1, 11) if loop.checkpoint_due(s, False)] == [3, 6, 9, 10]
    epochs = LoopConfig(what="x", steps=5)  # checkpoints with each validation
    assert epochs.checkpoint_due(2, True) and not epochs.checkpoint_due(2, False)
    silent = LoopConfig(what="x", steps=5, validates=False, eval_every=1)
    assert not any(silent.validation_due(s, True) for s in range(1, 6))
    with pytest.raises(EilError, match="x: eval_every is 0; it must be at least 1"):
        LoopConfig(what="x", steps=5, eval_every=0)
    with pytest.raises(EilError, match="need a trainer that validates"):
        LoopConfig(what="x", steps=5, validates=False, best="best.pt")


def test_last_checkpoint(tmp_path):
    loop = LoopConfig(what="x", steps=5)
    assert loop.last_checkpoint(tmp_path) is None
    for step in (2, 10, 4):
        (tmp_path / loop.checkpoint.format(step=step)).write_bytes(b"")
    assert loop.last_checkpoint(tmp_path).name == "checkpoint_000010.pt"
    one = LoopConfig(what="x", steps=5, checkpoint="last.pt")
    assert one.last_checkpoint(tmp_path) is None
    (tmp_path / "last.pt").write_bytes(b"")
    assert one.last_checkpoint(tmp_path) == tmp_path / "last.pt"


def _head(run):
    return torch.load(run / "temporal.pt", weights_only=True)["head"]


def _same_run(a, b):
    ha, hb = _head(a), _head(b)
    assert all(torch.equal(ha[k], hb[k]) for k in ha)
    assert json.loads((a / "history.json").read_text()) == json.loads(
        (b / "history.json").read_text()
    )
    ma, mb = (json.loads((r / "metrics.json").read_text()) for r in (a, b))
    assert {k: v for k, v in ma.items() if k != "train_seconds"} == {
        k: v for k, v in mb.items() if k != "train_seconds"
    }


def test_temporal_head_resumes_where_it_stopped(data, tmp_path, monkeypatch):
    """Stopped after a checkpoint and resumed, or trained in two legs of a growing length,
    the temporal head ends exactly where one uninterrupted run does."""
    monkeypatch.setattr(temporal, "CHECKPOINT_EVERY", 3)
    cfg = TemporalConfig(encoder=data["encoder"], data=data["demos"], steps=8, hidden=8)
    train_temporal(cfg, tmp_path / "straight")

    def stop(step, loss):
        if step == 5:  # after the checkpoint at 3: updates 4 and 5 are made again
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_temporal(cfg, tmp_path / "stopped", on_step=stop)
    assert not (tmp_path / "stopped" / "temporal.pt").exists()
    with pytest.raises(EilError, match="options differ from those given: hidden"):
        train_temporal(cfg.model_copy(update={"hidden": 4}), tmp_path / "stopped", resume=True)
    train_temporal(cfg, tmp_path / "stopped", resume=True)
    _same_run(tmp_path / "straight", tmp_path / "stopped")
    assert "resumed from checkpoint_000003.pt" in (tmp_path / "stopped" / "log.txt").read_text()

    train_temporal(cfg.model_copy(update={"steps": 4}), tmp_path / "legs")
    m = train_temporal(cfg, tmp_path / "legs", resume=True)
    assert m["steps"] == 8
    _same_run(tmp_path / "straight", tmp_path / "legs")


def test_a_stored_config_with_a_removed_option(data, tmp_path):
    """An earlier run's config.json may name an option that is gone: with the value it
    always had, a resume drops it; with another, one line says so."""
    cfg = TemporalConfig(encoder=data["encoder"], data=data["demos"], steps=2, hidden=4)
    out = tmp_path / "t"
    train_temporal(cfg, out)
    stored = json.loads((out / "config.json").read_text())
    (out / "config.json").write_text(json.dumps({**stored, "batch_demos": 16}))
    m = train_temporal(cfg.model_copy(update={"steps": 3}), out, resume=True)
    assert m["steps"] == 3
    (out / "config.json").write_text(json.dumps({**stored, "batch_demos": 4}))
    with pytest.raises(EilError, match="batch_demos 4 is no longer an option .* uses 16"):
        train_temporal(cfg, out, resume=True)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs torchrun")
def test_temporal_head_under_torchrun(data, tmp_path):
    """The temporal head trains data-parallel (2 CPU processes, gloo) through the loop."""
    env = {**os.environ, **TORCHRUN_ENV}
    cmd = [
        *EIL_TORCHRUN,
        *("embed", "temporal"),
        *("--encoder", str(data["encoder"]), "--data", str(data["demos"])),
        *("--steps", "3", "--hidden", "4", "--out", str(tmp_path / "t")),
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads((tmp_path / "t" / "metrics.json").read_text())
    assert m["steps"] == 3 and (tmp_path / "t" / "temporal.pt").is_file()

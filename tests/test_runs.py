"""Run folders eil owns: what --force may delete, locks against a second writer, the
complete marker, resume checks, non-finite losses, options that do not apply."""

import json
import multiprocessing as mp
import shutil

import h5py
import numpy as np
import pytest

from eil import EilError
from eil.config import validate_options
from eil.data.dataset import Dataset, save_demo_arrays
from eil.embed.train import EmbedTrainConfig, train
from eil.policy.train import BCTrainConfig, train_policy
from eil.runs import MARKER, RunDir, is_complete, read_marker
from eil.stages.collect import collect, make_config
from eil.stages.evaluate import EVAL_SEED_BASE
from eil.stages.run import collection_seeds

TRAIN = ["--backbone", "conv", "--batch-size", "16", "--val-demos", "1"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {
        "cont": collect(make_config("reach", episodes=3, image_size=32), root / "c.h5"),
        "disc": collect(
            make_config("reach", episodes=3, image_size=32, action_space="discrete"), root / "d.h5"
        ),
        "stir": collect(make_config("stir", episodes=3, image_size=32), root / "s.h5"),
    }


def _cfg(path, **kw):
    base = {"data": path, "backbone": "conv", "epochs": 1, "batch_size": 16, "val_demos": 1}
    return BCTrainConfig(**(base | kw))


def test_force_never_deletes_a_folder_eil_did_not_make(data, tmp_path, eil_cli):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    r = eil_cli("train", "--data", data["cont"], "--out", precious, "--force", *TRAIN)
    assert r.returncode == 2 and "not made by eil" in r.stderr, r.stderr
    assert (precious / "thesis.tex").read_text() == "years of work"


def test_force_never_deletes_the_commands_own_input(data, tmp_path, eil_cli):
    run = tmp_path / "d2"
    train_policy(_cfg(data["cont"]), run)  # an eil run folder ...
    shutil.copy(data["cont"], run / "good.h5")  # ... that now holds the input
    for args in (
        ["train", "--data", run / "good.h5", "--out", run, "--force", *TRAIN],
        ["embed", "train", "--data", run / "good.h5", "--out", run, "--force", "--steps", "1"],
    ):
        r = eil_cli(*args)
        assert r.returncode == 2 and "holds this command's input" in r.stderr, r.stderr
        assert (run / "good.h5").is_file()


def test_force_replaces_an_eil_run_and_marks_it_complete(data, tmp_path):
    out = tmp_path / "run"
    train_policy(_cfg(data["cont"]), out)
    assert is_complete(out) and read_marker(out)["complete"] is True
    (out / "stale.txt").write_text("from the first run")
    train_policy(_cfg(data["cont"]), out, force=True)
    assert not (out / "stale.txt").exists() and is_complete(out)


def test_run_force_checks_the_profile_before_deleting(tmp_path, eil_cli):
    out = tmp_path / "run"
    RunDir(out).close()  # a folder eil made
    (out / "pipeline.json").write_text("{}")
    (out / "keep.txt").write_text("keep")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\npolicy:\n  no_such_key: 1\n")
    r = eil_cli("run", "--task", "reach", "--profile", bad, "--out", out, "--force")
    assert r.returncode == 2 and "no_such_key" in r.stderr, r.stderr
    assert (out / "keep.txt").is_file()


def test_run_refuses_a_corrupt_pipeline_json_in_one_line(tmp_path, eil_cli):
    out = tmp_path / "run"
    RunDir(out).close()
    (out / "pipeline.json").write_bytes(b"\x00\xff not json")
    r = eil_cli("run", "--task", "reach", "--profile", "tiny", "--out", out)
    assert r.returncode == 2 and "pipeline.json" in r.stderr and "Traceback" not in r.stderr


def _hold(path, ready, done):
    with RunDir(path):
        ready.set()
        done.wait(30)


def test_a_second_writer_of_a_run_folder_is_refused(data, tmp_path, eil_cli):
    out = tmp_path / "run"
    ctx = mp.get_context("spawn")
    ready, done = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_hold, args=(out, ready, done))
    holder.start()
    try:
        assert ready.wait(120)  # the child imports torch first
        r = eil_cli("train", "--data", data["cont"], "--out", out, "--force", *TRAIN)
        assert r.returncode == 2 and "already being written" in r.stderr, r.stderr
        assert f"pid {holder.pid}" in r.stderr
    finally:
        done.set()
        holder.join(30)
    with RunDir(out, force=True):  # released with its holder
        pass


def test_eval_refuses_a_policy_whose_training_did_not_finish(data, tmp_path, eil_cli):
    pol = tmp_path / "pol"

    def stop(epoch, batch, loss):
        if epoch == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train_policy(_cfg(data["cont"], epochs=3), pol, on_batch=stop)
    assert (pol / "best.pt").is_file() and not is_complete(pol)
    args = ["eval", "--task", "reach", "--policy", pol, "--episodes", "1", "--seeds", "1"]
    r = eil_cli(*args, "--out", tmp_path / "e1")
    assert r.returncode == 2 and "stopped before the end" in r.stderr, r.stderr
    r = eil_cli(*args, "--out", tmp_path / "e2", "--allow-incomplete")
    assert r.returncode == 0 and "warning" in r.stderr, r.stderr
    train_policy(_cfg(data["cont"], epochs=3), pol, resume=True)
    assert is_complete(pol)


def test_resume_refuses_changed_data_and_conflicting_options(data, tmp_path, eil_cli):
    src = tmp_path / "d.h5"
    shutil.copy(data["cont"], src)
    out = tmp_path / "run"
    r = eil_cli("train", "--data", src, "--out", out, "--epochs", "1", *TRAIN)
    assert r.returncode == 0, r.stderr
    r = eil_cli("train", "--data", src, "--out", out, "--resume", "--lr", "0.1", *TRAIN)
    assert r.returncode == 2 and "lr (stored 0.0003, given 0.1)" in r.stderr, r.stderr
    with h5py.File(src, "a") as f:  # re-collected, say
        f.attrs["note"] = "changed"
    r = eil_cli("train", "--data", src, "--out", out, "--resume", "--epochs", "2", *TRAIN)
    assert r.returncode == 2 and "changed since the run started" in r.stderr, r.stderr
    stored = json.loads((out / "inputs.json").read_text())["data"]["sha256"]
    assert stored != "" and is_complete(out)  # the refused resumes changed nothing


def test_resume_does_not_depend_on_the_working_directory(data, tmp_path, eil_cli):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    shutil.copy(data["cont"], tmp_path / "a" / "d.h5")
    r = eil_cli(
        "train", "--data", "d.h5", "--out", "run", "--epochs", "1", *TRAIN, cwd=tmp_path / "a"
    )
    assert r.returncode == 0, r.stderr
    config = json.loads((tmp_path / "a" / "run" / "config.json").read_text())
    assert config["data"] == str(tmp_path / "a" / "d.h5")
    r = eil_cli(
        "train",
        "--data",
        tmp_path / "a" / "d.h5",
        "--out",
        tmp_path / "a" / "run",
        "--resume",
        "--epochs",
        "2",
        cwd=tmp_path / "b",
    )
    assert r.returncode == 0, r.stderr


def test_a_non_finite_loss_stops_training_with_the_step(data, tmp_path, eil_cli):
    r = eil_cli("train", "--data", data["cont"], "--out", tmp_path / "p", "--lr", "1e30", *TRAIN)
    assert r.returncode == 2 and "loss is nan at step" in r.stderr.lower(), r.stderr
    assert not is_complete(tmp_path / "p")


def test_metrics_are_valid_json_even_with_non_finite_values(tmp_path):
    with RunDir(tmp_path / "r") as run:
        run.write_json("m.json", {"a": float("nan"), "b": [np.float32("inf"), 1.5]})
    text = (tmp_path / "r" / "m.json").read_text()
    assert json.loads(text) == {"a": None, "b": [None, 1.5]}
    assert "NaN" not in text and "Infinity" not in text
    assert (tmp_path / "r" / MARKER).is_file()


def test_steps_is_the_number_of_updates(data, tmp_path):
    m = train_policy(_cfg(data["cont"], steps=3), tmp_path / "s")
    assert m["steps"] == 3


@pytest.mark.parametrize(
    "args, message",
    [
        (["--loss", "huber"], "for continuous actions"),
        (["--no-state-velocity"], "state-velocity does not apply without --use-state"),
    ],
)
def test_train_options_that_do_not_apply_are_errors(data, tmp_path, args, message, eil_cli):
    r = eil_cli("train", "--data", data["disc"], "--out", tmp_path / "p", *TRAIN, *args)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert not (tmp_path / "p").exists()


def test_align_refuses_nan_options_and_two_embedding_sources(data, tmp_path, eil_cli):
    with Dataset(data["cont"]) as ds:
        lengths = [len(ep) for ep in ds]
    rng = np.random.default_rng(0)
    embs = [np.cumsum(rng.normal(size=(n, 4)), 0).astype(np.float32) for n in lengths]
    npz = save_demo_arrays(tmp_path / "e.npz", embs, data["cont"])
    base = ["align", "--data", data["cont"], "--embeddings", npz]
    for extra, message in (
        (["--gap-ratio", "nan"], "key 'gap_ratio': Input should be a finite number"),
        (["--stop-ratio", "nan"], "key 'stop_ratio': Input should be a finite number"),
        (["--encoder", tmp_path], "not both"),
        (["--method", "dtw", "--reference", npz, "--lookahead", "3"], "--lookahead does not"),
    ):
        r = eil_cli(*base, *extra, "--out", tmp_path / "a")
        assert r.returncode == 2 and message in r.stderr, (extra, r.stderr)
        assert not (tmp_path / "a").exists()


def test_embed_refuses_validation_demos_of_another_task(data, tmp_path, eil_cli):
    cfg = EmbedTrainConfig(data=data["cont"], val_data=data["stir"], steps=1, frames=4)
    with pytest.raises(EilError, match="stir demos, but the training data is of reach"):
        train(cfg, tmp_path / "e")
    assert not (tmp_path / "e").exists()
    r = eil_cli(
        "embed", "train", "--data", data["cont"], "--out", tmp_path / "e", "--aux-weight", "2"
    )
    assert r.returncode == 2 and "--aux-weight does not apply without --aux" in r.stderr


def test_read_marker_is_none_for_a_foreign_folder(tmp_path):
    assert read_marker(tmp_path) is None and not is_complete(tmp_path)
    (tmp_path / MARKER).write_text("[1, 2]")  # not an object: not a marker
    assert read_marker(tmp_path) is None


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_nan_and_inf_options_are_refused(data, value):
    for model, key in ((BCTrainConfig, "lr"), (EmbedTrainConfig, "temperature")):
        with pytest.raises(EilError, match=f"key '{key}': Input should be a finite number"):
            validate_options(model, {"data": data["cont"], key: value}, "options")


@pytest.mark.parametrize(
    "args, message",
    [
        (["eval", "--action-space", "discrete"], "--action-space does not apply to a trained"),
        (["deploy", "--host", "127.0.0.2"], "--host does not apply to --robot sim"),
    ],
)
def test_eval_and_deploy_options_that_do_not_apply(data, tmp_path, eil_cli, args, message):
    pol = tmp_path / "pol"
    train_policy(_cfg(data["cont"]), pol)
    r = eil_cli(*args, "--policy", pol, "--out", tmp_path / "o")
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


def test_run_seed_derives_every_collection_seed_and_until_stops_early(tmp_path, eil_cli):
    """eil run --seed S collects from S*3000 + 0/1000/2000, recorded in pipeline.json and in
    each dataset; --until collect stops there, incomplete, and a rerun of another seed into
    the folder is refused in one line."""

    out = tmp_path / "run"
    r = eil_cli("run", "--profile", "tiny", "--seed", "3", "--until", "collect", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "stopped here (--until collect)" in r.stdout
    info = json.loads((out / "pipeline.json").read_text())
    assert info["seed"] == 3
    assert info["collection_seeds"] == {"extraneous": 9000, "perfect": 10000, "heldout": 11000}
    for name, seed in info["collection_seeds"].items():
        with h5py.File(out / "data" / f"{name}.h5") as f:
            assert json.loads(f.attrs["config"])["seed"] == seed, name
    assert not (out / "embed").exists() and not is_complete(out)
    r = eil_cli("run", "--profile", "tiny", "--seed", "4", "--until", "collect", "--out", out)
    assert r.returncode == 2 and "seed 3, not 4" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert collection_seeds(0, 3) == {"extraneous": 0, "perfect": 1000, "heldout": 2000}
    clash = (EVAL_SEED_BASE - 1000) // 3000  # a run seed whose perfect demos are evaluated on
    with pytest.raises(EilError, match="one of the evaluation seeds"):
        collection_seeds(clash, 1000)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--method", "nn", "--tie-ratio", "0.5"], "--tie-ratio does not apply to --method nn"),
        (["--method", "dtw", "--lookahead", "5"], "--lookahead does not apply to --method dtw"),
        (["--tie-ratio", "-1"], "UVA options"),
    ],
)
def test_align_refuses_uva_options_that_do_not_apply_or_do_not_validate(
    tmp_path, eil_cli, args, message
):
    r = eil_cli("align", "--data", tmp_path / "d.h5", "--out", tmp_path / "o", *args)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()

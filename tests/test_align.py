"""The reference aligners (NN, DTW), the selection metrics, and `eil align` with its files:
selection, report, plot, the choice between encoders, refusals."""

import json
import shutil
from functools import cache

import h5py
import numpy as np
import pytest
from synthetic_demos import recall_and_task_kept, synthetic_demos

from eil import EilError
from eil.align import dtw, nn
from eil.align.files import load_selection, save_selection
from eil.align.metrics import selection_metrics
from eil.align.reference import dtw_path
from eil.align.uva import few_demos_warning
from eil.data.dataset import Dataset, checksum
from eil.data.video import RED, mark_frames
from eil.stages.collect import collect, make_config


def test_nn_and_dtw_with_a_clean_reference():
    embs, labels = synthetic_demos(10, where="random", seed=8)
    ref = synthetic_demos(1, excursion=0, seed=8)[0][0]
    for method in (nn, dtw):
        recall, kept = recall_and_task_kept(method(embs, ref), labels)
        assert recall >= 0.8, (method.__name__, recall)
        assert kept >= 0.6, (method.__name__, kept)
    with pytest.raises(EilError, match="width"):
        nn(embs, ref[:, :5])


def test_dtw_path_is_the_optimal_monotone_path():
    cost = np.array([[0, 5, 5, 5], [5, 0, 0, 5], [5, 5, 5, 0]], float)
    rows, cols = dtw_path(cost)
    assert list(zip(rows, cols, strict=True)) == [(0, 0), (1, 1), (1, 2), (2, 3)]
    rng = np.random.default_rng(0)
    for _ in range(5):  # against a brute-force recursion on small random matrices
        c = rng.random((4, 5))
        rows, cols = dtw_path(c)
        assert (np.diff(rows) >= 0).all() and (np.diff(cols) >= 0).all()
        assert c[rows, cols].sum() == pytest.approx(_brute_dtw(c))


def _brute_dtw(c):
    @cache
    def best(i, j):
        if i == 0 and j == 0:
            return c[0, 0]
        options = [
            best(a, b) for a, b in ((i - 1, j - 1), (i - 1, j), (i, j - 1)) if a >= 0 and b >= 0
        ]
        return c[i, j] + min(options)

    return best(c.shape[0] - 1, c.shape[1] - 1)


def test_selection_metrics_by_hand():
    keep = [np.array([1, 1, 0, 0, 1, 1], bool)]
    extra = [np.array([0, 0, 1, 1, 1, 0], bool)]
    m = selection_metrics(keep, extra)["overall"]
    assert m["extraneous_share_before"] == pytest.approx(3 / 6)
    assert m["extraneous_share_after"] == pytest.approx(1 / 4)
    assert m["task_kept"] == pytest.approx(1.0)
    assert m["precision"] == pytest.approx(1.0) and m["recall"] == pytest.approx(2 / 3)
    assert m["f1"] == pytest.approx(0.8)


# ---- the CLI, on a small real dataset with synthetic embeddings ---------------------------


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("align")
    cfg = make_config("reach", episodes=4, image_size=16)
    return collect(cfg, root / "d.h5")


def _embeddings_for(dataset, path, corrupt=None):
    with Dataset(dataset) as ds:
        lengths = [len(ds[i]) for i in range(len(ds))]
        labels = [ds[i].extraneous for i in range(len(ds))]
    rng = np.random.default_rng(0)
    arrays = {}
    for i, (n, lab) in enumerate(zip(lengths, labels, strict=True)):
        t = np.cumsum(~lab) / max(1, (~lab).sum())  # task progress, flat during excursions
        e = np.stack([np.sin(3 * t), np.cos(3 * t), t], 1) + 0.01 * rng.normal(size=(n, 3))
        e[lab] += np.array([0.0, 0.0, 2.0])  # excursions leave the path
        arrays[f"demo_{i}"] = e.astype(np.float32)
    sha = checksum(dataset)
    if corrupt == "count":
        arrays.pop(f"demo_{len(lengths) - 1}")
    elif corrupt == "length":
        arrays["demo_0"] = arrays["demo_0"][:-1]
    elif corrupt == "nan":
        arrays["demo_1"][0, 0] = np.nan
    elif corrupt == "checksum":
        sha = "0" * 64
    elif corrupt == "noise":  # an encoder that learnt nothing: no path, no excursions
        arrays = {k: rng.normal(size=v.shape).astype(np.float32) for k, v in arrays.items()}
    np.savez(path, **arrays, dataset_path=str(dataset), dataset_sha256=sha, encoder="test")
    return path


def test_align_cli_writes_selection_report_and_plot(dataset, tmp_path, eil_cli):
    emb = _embeddings_for(dataset, tmp_path / "e.npz")
    r = eil_cli("align", "--data", dataset, "--embeddings", emb, "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    assert "| uva |" in r.stdout
    for name in ("selection.npz", "report.json", "alignment.png"):
        assert (tmp_path / "run" / name).stat().st_size > 0

    report = json.loads((tmp_path / "run" / "report.json").read_text())
    overall = report["metrics"]["overall"]
    assert overall["recall"] >= 0.8 and overall["task_kept"] >= 0.9, overall
    assert len(report["quality"]["per_demo"]) == 4
    assert report["robot"] == "sim"  # where the demos came from: the paper's table to set beside
    assert report["short_jump_split"] is None  # keep_short_jumps is off by default
    assert report["quality"]["overall"]["supported_kept"] >= 0.8, report["quality"]
    r = eil_cli("info", dataset, "--selection", tmp_path / "run" / "selection.npz")
    assert r.returncode == 0 and "task frames kept" in r.stdout and "label-free:" in r.stdout
    sheet = tmp_path / "sheet.png"
    r = eil_cli("video", dataset, "--selection", tmp_path / "run" / "selection.npz", "--out", sheet)
    assert r.returncode == 0 and sheet.stat().st_size > 0, r.stderr
    # nn with a reference given as embeddings
    r = eil_cli(
        "align",
        "--data",
        dataset,
        "--embeddings",
        emb,
        "--method",
        "nn",
        "--reference",
        emb,
        "--reference-episode",
        "0",
        "--out",
        tmp_path / "nn",
    )
    assert r.returncode == 0, r.stderr


def test_align_cli_drops_the_sims_excursions_by_their_returns(dataset, tmp_path, eil_cli):
    """--returns only: the sim demonstrator's excursions, found from the gripper's path
    alone (here with embeddings that know nothing of them), and the count in the report."""
    emb = _embeddings_for(dataset, tmp_path / "e.npz", "noise")
    out = tmp_path / "run"
    r = eil_cli("align", "--data", dataset, "--embeddings", emb, "--returns", "only", "--out", out)
    assert r.returncode == 0, r.stderr
    report = json.loads((out / "report.json").read_text())
    m = report["metrics"]["overall"]
    assert m["recall"] >= 0.9 and m["task_kept"] >= 0.95, m
    assert report["options"]["returns"] == "only" and report["returns"]["frames"] > 0
    assert report["returns"]["closure"] == 0.2 and report["returns"]["clean_share"] is None


def test_align_cli_chooses_between_encoders_without_labels(dataset, tmp_path, eil_cli):
    """Several --embeddings: UVA aligns each, and the one whose selection scores best
    without labels is kept (here the encoder that follows the task, not the noise)."""
    noise = _embeddings_for(dataset, tmp_path / "noise.npz", "noise")
    good = _embeddings_for(dataset, tmp_path / "good.npz")
    out = tmp_path / "run"
    r = eil_cli(
        "align", "--data", dataset, "--embeddings", noise, "--embeddings", good, "--out", out
    )
    assert r.returncode == 0, r.stderr
    assert f"kept the alignment of {good}" in r.stdout

    report = json.loads((out / "report.json").read_text())
    assert report["encoder_candidate"] == 1 and report["embeddings"] == str(good)
    assert [c["encoder"] for c in report["candidates"]] == [0, 1]
    r = eil_cli(
        "align", "--data", dataset, "--embeddings", noise, "--embeddings", good,
        "--method", "nn", "--reference", good, "--out", tmp_path / "nn",
    )  # fmt: skip
    assert r.returncode == 2 and "aligns one encoder's embeddings, got 2" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_align_cli_estimates_against_clean_demos(dataset, tmp_path, eil_cli):
    """--clean: demos without an excursion (here the task frames of the same demos), whose
    estimates the report, eil info and the choice take up; a dataset needs --encoder."""
    emb = _embeddings_for(dataset, tmp_path / "e.npz")
    with Dataset(dataset) as ds:
        labels = [ds[i].extraneous for i in range(len(ds))]
    z = np.load(emb)
    clean = tmp_path / "clean.npz"
    np.savez(clean, **{f"demo_{i}": z[f"demo_{i}"][~lab] for i, lab in enumerate(labels)})
    out = tmp_path / "run"
    r = eil_cli("align", "--data", dataset, "--embeddings", emb, "--clean", clean, "--out", out)
    assert r.returncode == 0, r.stderr
    assert "against the clean demos" in r.stdout, r.stdout
    report = json.loads((out / "report.json").read_text())
    q, m = report["quality"]["overall"], report["metrics"]["overall"]
    assert abs(q["clean_extraneous_before"] - m["extraneous_share_before"]) <= 0.1, (q, m)
    assert q["clean_task_kept"] >= 0.85 and report["clean"] == [str(clean)], q
    r = eil_cli("info", dataset, "--selection", out / "selection.npz")
    assert r.returncode == 0 and "against the clean demos" in r.stdout, r.stdout
    r = eil_cli(
        "align", "--data", dataset, "--embeddings", emb, "--clean", dataset, "--out", out, "--force"
    )
    assert r.returncode == 2 and "embedded with --encoder" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "corrupt,message",
    [
        ("count", "3 demos, but"),
        ("length", "demo_0 has"),
        ("nan", "NaN"),
        ("checksum", "another dataset"),
    ],
)
def test_align_cli_refuses_mismatched_embeddings(dataset, tmp_path, corrupt, message, eil_cli):
    emb = _embeddings_for(dataset, tmp_path / "e.npz", corrupt)
    r = eil_cli("align", "--data", dataset, "--embeddings", emb, "--out", tmp_path / "run")
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_align_cli_reference_errors(dataset, tmp_path, eil_cli):
    emb = _embeddings_for(dataset, tmp_path / "e.npz")
    r = eil_cli(
        "align", "--data", dataset, "--embeddings", emb, "--method", "nn", "--out", tmp_path / "a"
    )
    assert r.returncode == 2 and "needs a perfect --reference" in r.stderr
    r = eil_cli(
        "align",
        "--data",
        dataset,
        "--embeddings",
        emb,
        "--method",
        "dtw",
        "--reference",
        emb,
        "--reference-episode",
        "9",
        "--out",
        tmp_path / "b",
    )
    assert r.returncode == 2 and "--reference-episode 9" in r.stderr
    r = eil_cli(
        "align",
        "--data",
        dataset,
        "--embeddings",
        emb,
        "--method",
        "dtw",
        "--reference",
        dataset,
        "--reference-episode",
        "9",
        "--out",
        tmp_path / "c",
    )
    assert r.returncode == 2 and "--reference-episode 9" in r.stderr


def test_selection_of_another_dataset_is_refused(dataset, tmp_path):
    other = collect(make_config("reach", episodes=4, image_size=16, seed=9), tmp_path / "o.h5")
    sel = save_selection(tmp_path / "s.npz", [np.ones(3, bool)] * 4, other, "uva")
    with pytest.raises(EilError, match="another dataset"):
        load_selection(sel, dataset)


def test_a_selection_of_unlabelled_demos_is_judged_by_its_label_free_quality(
    dataset, tmp_path, eil_cli
):
    """A user's own demos carry no labels: eil align and eil info --selection report the
    label-free quality alone, and a selection without one has nothing to be scored by."""

    bare = tmp_path / "bare.h5"
    shutil.copy(dataset, bare)
    with h5py.File(bare, "r+") as f:
        for name in f["data"]:
            del f["data"][name]["extraneous"]
    emb = _embeddings_for(dataset, tmp_path / "e.npz")
    z = dict(np.load(emb))

    np.savez(emb, **{**z, "dataset_sha256": checksum(bare), "dataset_path": str(bare)})
    r = eil_cli("align", "--data", bare, "--embeddings", emb, "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    assert "no labels" in r.stdout and "label-free:" in r.stdout and "stability" in r.stdout
    r = eil_cli("info", bare, "--selection", tmp_path / "run" / "selection.npz")
    assert r.returncode == 0, r.stderr
    assert "label-free:" in r.stdout and "task frames kept" not in r.stdout
    old = tmp_path / "old.npz"  # as eil wrote selections before they recorded a quality
    z = dict(np.load(tmp_path / "run" / "selection.npz"))
    del z["quality"]
    np.savez(old, **z)
    r = eil_cli("info", bare, "--selection", old)
    assert r.returncode != 0 and "records no label-free quality" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_video_washes_out_the_frames_a_selection_dropped():
    rgb = np.zeros((3, 4, 4, 3), np.uint8)
    out = mark_frames(rgb, np.array([False, True, True]), scale=2, border=1,
                      dropped=np.array([True, False, True]))  # fmt: skip
    centre = out[:, 4, 4]  # inside the border
    assert (centre[1] == 0).all() and (centre[0] > 150).all() and (centre[2] > 150).all()
    assert (out[1, 0, 4] == RED).all() and (out[2, 0, 4] == RED).all()  # labels framed
    assert (out[0, 0, 4] == 255).all()  # no label: the white margin


def test_align_warns_when_too_few_demos_vote(tmp_path, eil_cli):
    two = collect(make_config("reach", episodes=2, image_size=16), tmp_path / "two.h5")
    emb = _embeddings_for(two, tmp_path / "e.npz")
    r = eil_cli("align", "--data", two, "--embeddings", emb, "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    assert "warning: UVA on 2 demos" in r.stderr, r.stderr

    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["warnings"] == [few_demos_warning(2)]

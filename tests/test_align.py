import json
import shutil
from functools import cache

import h5py
import numpy as np
import pytest
from synthetic_demos import synthetic_demos
from uva_naive import uva_loop

from eil import EilError
from eil.align import UVAConfig, dtw, nn, uva, uva_alignment
from eil.align.files import load_selection, save_selection
from eil.align.metrics import selection_metrics
from eil.align.reference import dtw_path
from eil.align.uva import FEW_DEMOS, few_demos_warning, uva_join
from eil.data.dataset import Dataset, checksum
from eil.data.video import RED, mark_frames
from eil.stages.collect import collect, make_config


def _scores(keep, labels):
    m = selection_metrics(keep, labels)["overall"]
    return m["recall"], m["task_kept"]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("where", ["middle", "random", "goback"])
def test_uva_drops_excursions_and_keeps_the_task(seed, where):
    embs, labels = synthetic_demos(20, where=where, seed=seed)
    recall, kept = _scores(uva(embs), labels)
    assert recall >= 0.9 and kept >= 0.9, (recall, kept)


@pytest.mark.parametrize("seed", [0, 1])
def test_uva_keeps_clean_demos(seed):
    embs, labels = synthetic_demos(20, excursion=0, seed=seed)
    keep = uva(embs)
    assert np.mean(np.concatenate(keep)) >= 0.95


def test_uva_with_very_different_lengths():
    embs, labels = synthetic_demos(20, where="random", length_jitter=0.5, seed=3)
    assert max(map(len, embs)) > 2 * min(map(len, embs)) - 16
    recall, kept = _scores(uva(embs), labels)
    assert recall >= 0.85 and kept >= 0.85, (recall, kept)


@pytest.mark.parametrize("k", [10, 40])
def test_uva_keeps_the_task_of_demos_paced_unlike_the_others(k):
    """Demos that take from 15 to 60 frames for the same task (the range of Push's): when a
    stalled round pushed every demo on, the quick ones ran ahead of the reference a frame
    each time until the stop rule ended them (mean task kept 64 % with 10 demos, 89 % with
    40, the worst 39 %)."""
    for seed in range(5):
        embs, labels = synthetic_demos(k, length=38, where="random", length_jitter=0.6, seed=seed)
        m = selection_metrics(uva(embs), labels)["overall"]
        assert m["extraneous_share_after"] <= 0.05 and m["task_kept"] >= 0.95, (seed, m)


@pytest.mark.parametrize("where", ["start", "end"])
def test_uva_excursions_at_the_edges(where):
    embs, labels = synthetic_demos(20, where=where, seed=4)
    recall, kept = _scores(uva(embs), labels)
    # the first frame is always a voting frame, so a start excursion keeps at least one frame
    assert recall >= 0.8 and kept >= 0.9, (recall, kept)


@pytest.mark.parametrize("k", [3, 10])
@pytest.mark.parametrize("where", ["start", "end", "random", "goback"])
def test_uva_on_small_demo_sets(where, k):
    """A handful of demos, the stretch where real demos have it (fumbling before starting,
    after finishing, anywhere, or going back to redo a stretch): at most 5 % extraneous
    left, at least 85 % of the task kept (70 % with 3 demos), over five datasets."""
    for seed in range(5):
        embs, labels = synthetic_demos(k, where=where, seed=seed)
        m = selection_metrics(uva(embs), labels)["overall"]
        assert m["extraneous_share_after"] <= 0.05, (seed, m)
        assert m["task_kept"] >= (0.70 if k == 3 else 0.85), (seed, m)


def test_uva_keeps_the_pass_a_demo_resumed_from():
    """A demo that goes back to an earlier state and redoes the stretch holds each of those
    states twice or three times. A causal walk can always move on to a later copy and never
    back to an earlier one, so it keeps the last pass, the one the demo went on from: the
    undone pass and the way back are dropped, as a person cutting the demo would."""
    embs, labels = synthetic_demos(10, where="goback", seed=6)
    undone, redone = [], []
    for k, lab in zip(uva(embs), labels, strict=True):
        extraneous = np.flatnonzero(lab)
        undone.append(k[extraneous])
        redone.append(k[extraneous[-1] + 1 : extraneous[-1] + 1 + len(extraneous) // 2])
    undone, redone = np.concatenate(undone).mean(), np.concatenate(redone).mean()
    assert undone <= 0.2 and redone >= 0.8, (undone, redone)


def test_uva_with_two_demos():
    embs, labels = synthetic_demos(2, where="middle", seed=5)
    recall, kept = _scores(uva(embs), labels)
    assert recall >= 0.75 and kept >= 0.9, (recall, kept)


def test_few_demos_get_a_warning():
    assert "UVA on 2 demos" in few_demos_warning(2)
    assert few_demos_warning(FEW_DEMOS) is None


def test_uva_single_demo_is_a_clear_error():
    embs, _ = synthetic_demos(1)
    with pytest.raises(EilError, match="at least two demos"):
        uva(embs)


def test_uva_path_is_causal_and_masks_have_demo_shapes():
    embs, _ = synthetic_demos(8, where="random", seed=6)
    a = uva_alignment(embs)
    for e, keep, steps, frames in zip(embs, a.keep, a.steps, a.frames, strict=True):
        assert keep.shape == (len(e),) and keep.dtype == bool
        assert (np.diff(frames) > 0).all() and (np.diff(steps) > 0).all()
        assert keep[frames].all()


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"wait": False},
        {"max_voters": 4},
        {"lookahead": 6, "reference": "median"},
        {"stop_ratio": None, "gap_ratio": 0},
        {"normalize": "demo"},
    ],
)
def test_vectorised_uva_matches_the_plain_loop(options):
    embs, _ = synthetic_demos(9, length=25, where="random", seed=7)
    for a, b in zip(uva(embs, **options), uva_loop(embs, **options), strict=True):
        np.testing.assert_array_equal(a, b)


def test_demo_normalisation_ignores_each_demos_own_scale_and_offset():
    """Each demo's embedding scaled and shifted by its own amount (how far its goal is, say):
    plain UVA no longer finds the excursions; with ``normalize="demo"`` the result is the
    same as on the untouched demos, and still good."""
    embs, labels = synthetic_demos(20, where="random", seed=0)
    rng = np.random.default_rng(100)
    moved = [
        (rng.uniform(0.5, 2.0) * e + rng.normal(0, 0.3, size=e.shape[1])).astype(np.float32)
        for e in embs
    ]
    assert _scores(uva(moved), labels)[0] < 0.5
    for a, b in zip(uva(moved, normalize="demo"), uva(embs, normalize="demo"), strict=True):
        np.testing.assert_array_equal(a, b)
    recall, kept = _scores(uva(moved, normalize="demo"), labels)
    assert recall >= 0.8 and kept >= 0.9, (recall, kept)
    with pytest.raises(EilError, match="normalize"):
        uva(embs, normalize="global")


def test_without_waiting_a_short_demo_loses_its_end():
    """Why ``wait`` is on by default: the paper's literal walk pushes a demo that is shorter
    than the rest ahead of the reference, and the stop rule then ends it early."""
    embs, labels = synthetic_demos(20, excursion=0, seed=0)
    assert np.mean(np.concatenate(uva(embs, wait=False))) < np.mean(np.concatenate(uva(embs)))


def test_bad_embeddings_are_refused():
    embs, _ = synthetic_demos(3)
    embs[1][4, 2] = np.nan
    with pytest.raises(EilError, match="demo_1 contains NaN"):
        uva(embs)
    with pytest.raises(EilError, match="demo_0 has shape"):
        uva([np.zeros((0, 4)), np.zeros((3, 4))])
    with pytest.raises(EilError, match="no demos"):
        uva([])


def test_nn_and_dtw_with_a_clean_reference():
    embs, labels = synthetic_demos(10, where="random", seed=8)
    ref = synthetic_demos(1, excursion=0, seed=8)[0][0]
    for method in (nn, dtw):
        recall, kept = _scores(method(embs, ref), labels)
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


@pytest.mark.parametrize("where", ["middle", "random", "start", "end", "goback"])
def test_new_demos_joined_to_an_alignment_come_close_to_aligning_all_together(where):
    """20 new demos joined to the walk of 40 aligned ones (which replay theirs): as few
    extraneous frames left as aligning all 60 together (+0.5 point), and at least 92 % of
    their task frames kept (together 98-99 %: on these noisy synthetic paths the new demos
    skip a frame now and then; Reach's 20 new demos joined to a quick run: 93.4 % against
    93.5 %)."""

    embs, labels = synthetic_demos(60, where=where, seed=1)
    old = uva_alignment(embs[:40])
    paths = list(zip(old.steps, old.frames, old.distances, strict=True))
    joined = uva_join(embs[:40], paths, embs[40:], UVAConfig())
    joined = selection_metrics(joined.keep, labels[40:])["overall"]
    together = selection_metrics(uva_alignment(embs).keep[40:], labels[40:])["overall"]
    assert joined["extraneous_share_after"] <= together["extraneous_share_after"] + 0.005
    assert joined["task_kept"] >= 0.92, (joined, together)


def test_join_refuses_paths_that_do_not_fit():
    embs, _ = synthetic_demos(4)
    with pytest.raises(EilError, match="3 recorded paths for 2 old demos"):
        uva_join(embs[:2], [(np.zeros(1), np.zeros(1), np.zeros(1))] * 3, embs[2:], UVAConfig())

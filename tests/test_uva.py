"""UVA on synthetic demos: what it drops and keeps, its options, its cross-check against
the plain loop (tests/uva_naive.py), few demos, and new demos joined to an alignment."""

import numpy as np
import pytest
from synthetic_demos import recall_and_task_kept, synthetic_demos
from uva_naive import uva_loop

from eil import EilError
from eil.align import UVAConfig, uva, uva_alignment
from eil.align.fill import otsu_split, short_jump_split
from eil.align.metrics import selection_metrics
from eil.align.uva import FEW_DEMOS, few_demos_warning, uva_join


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("where", ["middle", "random", "goback"])
def test_uva_drops_excursions_and_keeps_the_task(seed, where):
    embs, labels = synthetic_demos(20, where=where, seed=seed)
    recall, kept = recall_and_task_kept(uva(embs), labels)
    assert recall >= 0.9 and kept >= 0.9, (recall, kept)


@pytest.mark.parametrize("seed", [0, 1])
def test_uva_keeps_clean_demos(seed):
    embs, labels = synthetic_demos(20, excursion=0, seed=seed)
    keep = uva(embs)
    assert np.mean(np.concatenate(keep)) >= 0.95


def test_uva_with_very_different_lengths():
    embs, labels = synthetic_demos(20, where="random", length_jitter=0.5, seed=3)
    assert max(map(len, embs)) > 2 * min(map(len, embs)) - 16
    recall, kept = recall_and_task_kept(uva(embs), labels)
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


@pytest.mark.parametrize("seed", [0, 1])
def test_tie_rule_keeps_a_flat_stretch_of_the_task(seed):
    """Through a stretch of near-equal frames (40 % of the task, 5 % of its progress) the
    nearest frame to the reference is any of them up to the look-ahead, and a walk that
    jumps to it drops those between (69-73 % of the task kept, seeds 0-3); the earliest
    near-nearest frame keeps them, and an excursion is still jumped over."""
    embs, labels = synthetic_demos(20, where="random", flat=0.4, noise=0.015, seed=seed)
    _, kept_nearest = recall_and_task_kept(uva(embs, lookahead=20), labels)
    recall, kept = recall_and_task_kept(uva(embs, lookahead=20, tie_ratio=0.5), labels)
    assert kept_nearest < 0.85, kept_nearest
    assert recall >= 0.9 and kept >= 0.95, (recall, kept)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_short_jumps_keep_what_a_slow_noisy_walk_skips(seed):
    """Demos paced from 0.4 to 1.6 times the mean, in noise the gap rule's "on the way"
    does not see through: slow demos skip task frames every round and only 51-59 % of the
    task is kept; the frames of the short jumps (against each demo's pace) are task frames,
    the excursions' jumps are long."""
    embs, labels = synthetic_demos(
        20, length=40, where="random", length_jitter=0.6, noise=0.05, seed=seed
    )
    before = selection_metrics(uva(embs, lookahead=20), labels)["overall"]
    filled = uva_alignment(embs, UVAConfig(lookahead=20, keep_short_jumps=True))
    after = selection_metrics(filled.keep, labels)["overall"]
    assert before["task_kept"] < 0.65, before
    assert filled.jump_split is not None and filled.jump_split > 1, filled.jump_split
    assert after["task_kept"] >= 0.95 and after["extraneous_share_after"] <= 0.03, after


@pytest.mark.parametrize("seed", [0, 1])
def test_short_jumps_are_none_when_no_walk_skips_a_task_frame(seed):
    """Near-exact embeddings: the only skips are the excursions, and a split among them alone
    would call the shorter excursions short (15-18 % extraneous kept); with the walks' plain
    steps beside them no skip falls with the steps, so nothing is filled."""
    embs, labels = synthetic_demos(20, length=40, where="random", length_jitter=0.3, seed=seed)
    alignment = uva_alignment(embs, UVAConfig(lookahead=20))
    skips = [np.diff(f)[np.diff(f) > 1] / np.diff(f).mean() for f in alignment.frames]
    assert otsu_split(np.log(np.concatenate(skips))) is not None
    assert short_jump_split(alignment.frames) is None
    filled = uva_alignment(embs, UVAConfig(lookahead=20, keep_short_jumps=True))
    assert filled.jump_split is None
    assert all((a == b).all() for a, b in zip(filled.keep, alignment.keep, strict=True))


def test_otsu_split_parts_two_groups_and_refuses_one_value():
    x = np.array([1.0, 1.1, 0.9, 1.0, 5.0, 5.2, 4.9])
    assert otsu_split(x) == 1.1
    assert otsu_split(np.ones(5)) is None
    assert short_jump_split([np.arange(10), np.arange(12)]) is None  # no walk skips


@pytest.mark.parametrize("where", ["start", "end"])
def test_uva_excursions_at_the_edges(where):
    embs, labels = synthetic_demos(20, where=where, seed=4)
    recall, kept = recall_and_task_kept(uva(embs), labels)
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
    recall, kept = recall_and_task_kept(uva(embs), labels)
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
        {"tie_ratio": 0.5},
        {"tie_ratio": 0.5, "wait": False, "lookahead": 6},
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
    assert recall_and_task_kept(uva(moved), labels)[0] < 0.5
    for a, b in zip(uva(moved, normalize="demo"), uva(embs, normalize="demo"), strict=True):
        np.testing.assert_array_equal(a, b)
    recall, kept = recall_and_task_kept(uva(moved, normalize="demo"), labels)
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

import numpy as np
import pytest
from synthetic_demos import recurring_excursions, synthetic_demos

from eil import EilError
from eil.align.choose import candidate_options, choose, label_free_score
from eil.align.metrics import selection_metrics
from eil.align.uva import UVAConfig, uva_alignment


def test_the_label_free_score_ranks_options_as_the_labels_do():
    """Demos of unequal lengths: a walk stopped at its first bump, one that never waits (a
    short demo is pushed past its end), one that looks 2 frames ahead (a long demo falls
    behind) and the defaults. The score, computed without labels, ranks them as the share
    of task frames kept does, and picks the defaults."""
    embs, labels = synthetic_demos(20, where="random", length_jitter=0.4, seed=7)
    options = candidate_options(
        UVAConfig(), [{"stop_ratio": 0.5}, {"wait": False}, {"lookahead": 2}, {}]
    )
    best, tried = choose([embs], options)
    kept = [selection_metrics(c.alignment.keep, labels)["overall"]["task_kept"] for c in tried]
    scores = [c.score for c in tried]
    assert list(np.argsort(scores)) == list(np.argsort(kept)) == [0, 1, 2, 3], (scores, kept)
    assert best == 3


def test_score_by_hand():
    overall = {"supported_kept": 0.9, "unsupported_kept_share": 0.05, "stability": 0.8}
    assert label_free_score(overall) == pytest.approx(0.9 - 0.05 - 0.2)
    assert label_free_score({"supported_kept": 1.0, "unsupported_kept_share": 0.0}) == 1.0


def test_candidates_are_checked():
    assert candidate_options(UVAConfig(lookahead=20), []) == [UVAConfig(lookahead=20)]
    merged = candidate_options(UVAConfig(lookahead=20), [{"normalize": "demo"}])
    assert merged == [UVAConfig(lookahead=20, normalize="demo")]
    with pytest.raises(EilError, match="align candidate 1"):
        candidate_options(UVAConfig(), [{}, {"lookahead": 0}])
    with pytest.raises(EilError, match="the same set"):
        candidate_options(UVAConfig(lookahead=20), [{}, {"lookahead": 20}])


def test_an_encoder_is_chosen_as_the_labels_would():
    """Two encoders' embeddings of the same demos: one that follows the task's progress, and
    one whose every frame is that plus noise as large as the progress itself (an encoder
    that learnt little). The score, computed without labels, keeps the first, whose
    selection the labels also rate higher; each candidate records its encoder."""
    embs, labels = synthetic_demos(12, seed=3)
    rng = np.random.default_rng(0)
    noisy = [e + 0.2 * rng.standard_normal(e.shape) for e in embs]
    options = candidate_options(UVAConfig(), [{}, {"normalize": "demo"}])
    best, tried = choose([noisy, embs], options)
    assert [c.encoder for c in tried] == [0, 0, 1, 1]
    assert tried[best].encoder == 1
    kept = {
        c.encoder: selection_metrics(c.alignment.keep, labels)["overall"]["task_kept"]
        for c in tried
        if c.options == options[0]
    }
    assert kept[1] > kept[0] + 0.05, kept
    with pytest.raises(EilError, match="no UVA options or no embeddings"):
        choose([], options)


def _blind(embs, labels):
    """An encoder that maps each excursion onto the task's path: its frames lie on the way
    from the frame before it to the frame after, as a slow stretch of the task would."""
    out = []
    for e, lab in zip(embs, labels, strict=True):
        b, at = e.copy(), np.flatnonzero(lab)
        if len(at):
            lo, hi = max(at[0] - 1, 0), min(at[-1] + 1, len(e) - 1)
            t = np.linspace(0, 1, len(at) + 2)[1:-1, None]
            b[at] = (1 - t) * e[lo] + t * e[hi]
        out.append(b)
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_an_encoder_blind_to_the_excursions_is_outvoted(seed):
    """Three encoders: one that hides each excursion on the task's path, and two that see
    them (the second noisier). The blind one's own score is the best (its support estimate
    cannot see what it hides, and it keeps more), but the consensus of the encoders' best
    selections drops the excursions, and its agreement with it loses the choice."""
    embs, labels = synthetic_demos(12, seed=seed, where="random")
    rng = np.random.default_rng(seed)
    noisier = [e + 0.01 * rng.standard_normal(e.shape) for e in embs]
    options = candidate_options(UVAConfig(), [{}, {"normalize": "demo"}])
    best, tried = choose([_blind(embs, labels), embs, noisier], options)
    left = [selection_metrics(c.alignment.keep, labels)["overall"] for c in tried]
    assert max(tried, key=lambda c: c.score).encoder == 0  # alone, the score is fooled
    assert left[0]["extraneous_share_after"] > 0.15
    assert tried[best].encoder != 0 and left[best]["extraneous_share_after"] <= 0.05
    assert tried[best].agreement > tried[0].agreement + 0.1


def test_with_one_encoder_the_choice_is_the_best_score():
    embs, _ = synthetic_demos(10, seed=5, where="random")
    options = candidate_options(UVAConfig(), [{}, {"normalize": "demo"}, {"stop_ratio": 0.5}])
    best, tried = choose([embs], options)
    assert best == int(np.argmax([c.score for c in tried]))
    assert tried[best].agreement == 1.0


def test_clean_demos_turn_the_choice_from_a_selection_that_keeps_the_excursions():
    """Excursions that every demo makes alike support each other, so support counts a
    selection that keeps them (a huge gap_ratio) as clean and more complete; the clean
    demos see them, and the choice goes to the one that drops them."""
    embs, labels, clean = recurring_excursions(30, seed=3)
    options = candidate_options(UVAConfig(), [{"gap_ratio": 8.0}, {}])
    left = [
        selection_metrics(uva_alignment(embs, o).keep, labels)["overall"]["extraneous_share_after"]
        for o in options
    ]
    assert left[0] >= 0.15 and left[1] <= 0.02, left
    assert choose([embs], options)[0] == 0  # blind support: the one that keeps them
    assert choose([embs], options, clean=[clean])[0] == 1
    with pytest.raises(EilError, match="2 encoders"):
        choose([embs], options, clean=[clean, clean])

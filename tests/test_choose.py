import numpy as np
import pytest
from synthetic_demos import synthetic_demos

from eil import EilError
from eil.align.choose import candidate_options, choose, label_free_score
from eil.align.metrics import selection_metrics
from eil.align.uva import UVAConfig


def test_the_label_free_score_ranks_options_as_the_labels_do():
    """Demos of unequal lengths: a walk stopped at its first bump, one that never waits (a
    short demo is pushed past its end), one that looks 2 frames ahead (a long demo falls
    behind) and the defaults. The score, computed without labels, ranks them as the share
    of task frames kept does, and picks the defaults."""
    embs, labels = synthetic_demos(20, where="random", length_jitter=0.4, seed=7)
    options = candidate_options(
        UVAConfig(), [{"stop_ratio": 0.5}, {"wait": False}, {"lookahead": 2}, {}]
    )
    best, tried = choose(embs, options)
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

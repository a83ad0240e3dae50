"""The label-free quality of a selection (eil/align/quality.py) against the label metrics
it estimates, on synthetic demos where both are known."""

import numpy as np
import pytest
from synthetic_demos import recurring_excursions, synthetic_demos

from eil import EilError
from eil.align.metrics import selection_metrics
from eil.align.quality import QualityConfig, frame_support, selection_quality
from eil.align.uva import UVAConfig, uva_alignment


def _both(k, noise, seed=4, **options):
    embs, labels = synthetic_demos(k, noise=noise, where="random", seed=seed, length_jitter=0.4)
    config = UVAConfig(**options)
    keep = uva_alignment(embs, config).keep
    quality = selection_quality(embs, keep, config).summary(keep)["overall"]
    return quality, selection_metrics(keep, labels)["overall"]


@pytest.mark.parametrize("k", [40, 10, 3])
def test_quality_estimates_the_label_metrics_of_a_good_selection(k):
    q, m = _both(k, noise=0.01)
    assert m["extraneous_share_after"] <= 0.01 and m["task_kept"] >= 0.9, m  # a good one
    assert q["unsupported_kept_share"] <= 0.01, q
    assert abs(q["supported_kept"] - m["task_kept"]) <= 0.05, (q, m)
    assert q["stability"] >= 0.9, q


def test_kept_excursions_lack_support():
    """A selection that keeps the excursions (a huge gap_ratio keeps every skipped frame)
    shows them as kept frames that no other demo supports."""
    q, m = _both(40, noise=0.01, gap_ratio=4.0)
    assert m["extraneous_share_after"] >= 0.04, m
    assert q["unsupported_kept_share"] >= 0.6 * m["extraneous_share_after"], (q, m)


@pytest.mark.parametrize("k", [40, 10])
def test_a_noisy_embedding_gives_an_unstable_selection(k):
    """Noise that makes UVA drop most of the task makes its selection depend on which
    other demos are there."""
    clean, _ = _both(k, noise=0.01)
    noisy, m = _both(k, noise=0.1)
    assert m["task_kept"] <= 0.5, m
    assert noisy["stability"] <= clean["stability"] - 0.15, (noisy, clean)


def test_support_marks_excursions_and_not_the_task():
    embs, labels = synthetic_demos(20, noise=0.01, where="middle", seed=1)
    supported = np.concatenate(frame_support(embs, QualityConfig()))
    labels = np.concatenate(labels)
    assert supported[~labels].mean() >= 0.98
    assert supported[labels].mean() <= 0.2


def test_quality_of_a_lone_demo_or_no_reruns():
    embs, _ = synthetic_demos(1, noise=0.01)
    keep = [np.ones(len(embs[0]), bool)]
    q = selection_quality(embs, keep, None)
    assert q.stability is None and q.supported[0].all()
    embs, _ = synthetic_demos(5, noise=0.01)
    keep = uva_alignment(embs).keep
    q = selection_quality(embs, keep, UVAConfig(), QualityConfig(subsets=0))
    assert q.stability is None and "stability" not in q.summary(keep)["overall"]


def _clean_demos(k=16, seed=4):
    """Demos of ``synthetic_demos``' task for ``seed`` without an excursion."""
    return synthetic_demos(k, noise=0.01, excursion=0, seed=seed, length_jitter=0.4)[0]


def test_clean_demos_see_excursions_that_support_misses():
    """Excursions every demo makes alike support each other; the clean demos, which hold
    the task alone, still see them."""
    embs, labels, clean = recurring_excursions(40, seed=3)
    every = [np.ones(len(e), bool) for e in embs]
    q = selection_quality(embs, every, clean=clean).summary(every)["overall"]
    share = np.concatenate(labels).mean()
    assert q["unsupported_kept_share"] <= 0.2 * share, q  # support is blind to them
    assert abs(q["clean_extraneous_before"] - share) <= 0.05, (q, share)
    assert q["clean_extraneous_left"] == q["clean_extraneous_before"]
    assert q["clean_task_kept"] >= 0.95, q


def test_clean_estimates_track_the_label_metrics():
    embs, labels = synthetic_demos(40, noise=0.01, where="random", seed=4, length_jitter=0.4)
    clean = _clean_demos()
    for gap in (0.5, 4.0):  # a good selection, and one that keeps the excursions
        config = UVAConfig(gap_ratio=gap)
        keep = uva_alignment(embs, config).keep
        q = selection_quality(embs, keep, config, clean=clean).summary(keep)["overall"]
        m = selection_metrics(keep, labels)["overall"]
        assert abs(q["clean_extraneous_left"] - m["extraneous_share_after"]) <= 0.03, (gap, q, m)
        assert abs(q["clean_task_kept"] - m["task_kept"]) <= 0.05, (gap, q, m)


def test_clean_estimates_need_two_clean_demos():
    embs, _ = synthetic_demos(5, noise=0.01)
    keep = uva_alignment(embs).keep
    with pytest.raises(EilError, match="at least 2"):
        selection_quality(embs, keep, clean=_clean_demos(1))


def test_clean_demos_of_another_encoder_are_refused():
    embs, _ = synthetic_demos(5, noise=0.01)
    keep = uva_alignment(embs).keep
    narrow = [e[:, :8] for e in _clean_demos(3)]
    with pytest.raises(EilError, match="width 8, the demos 32"):
        selection_quality(embs, keep, clean=narrow)

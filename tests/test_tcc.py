import numpy as np
import pytest
import torch

from eil.embed.tcc import tcc_loss, tcn_loss


def _softmax(x):
    e = np.exp(x - x.max())
    return e / e.sum()


def reference_tcc(embs, times, temperature, lam):
    """The paper's equations, one frame at a time, in float64 NumPy."""
    b = len(embs)
    losses = []
    for i in range(b):
        for j in range(b):
            if i == j:
                continue
            u, v, t = embs[i], embs[j], times[i]
            for k in range(len(u)):
                alpha = _softmax(-((u[k] - v) ** 2).sum(1) / temperature)
                v_tilde = alpha @ v
                beta = _softmax(-((v_tilde - u) ** 2).sum(1) / temperature)
                mu = beta @ t
                var = beta @ (t - mu) ** 2
                losses.append((t[k] - mu) ** 2 / var + lam * np.log(var))
    return float(np.mean(losses))


def test_tcc_matches_numpy_reference():
    rng = np.random.default_rng(0)
    for trial in range(5):
        b, f, d = 3 + trial % 2, 7 + trial, 5
        embs = rng.normal(size=(b, f, d))
        times = np.sort(rng.uniform(0, 1, size=(b, f)), axis=1)
        ours = tcc_loss(torch.tensor(embs), torch.tensor(times), 0.5, 1e-3).item()
        ref = reference_tcc(embs, times, 0.5, 1e-3)
        assert abs(ours - ref) / abs(ref) < 1e-6


def test_regression_loss_prefers_progress_order_to_a_shuffle():
    """The regression form predicts a frame's time: shuffling frames within a video (same
    points, other times) must cost more than the order that follows progress."""
    rng = np.random.default_rng(1)
    b, f = 4, 16
    times = np.tile(np.linspace(0, 1, f, endpoint=False), (b, 1))
    curve = np.stack([np.cos(3 * times), np.sin(3 * times), times], axis=-1)
    ordered = curve + 0.01 * rng.normal(size=curve.shape)
    shuffled = np.stack([ordered[i, rng.permutation(f)] for i in range(b)])
    t = torch.tensor(times)
    good = tcc_loss(torch.tensor(ordered), t, 0.1, 1e-3).item()
    bad = tcc_loss(torch.tensor(shuffled), t, 0.1, 1e-3).item()
    assert good < bad


def test_classification_loss_falls_as_videos_are_brought_together():
    """The classification form's target is the frame's identity, not its time, so it cannot
    see a within-video shuffle; what it rewards is frames of different videos at the same
    progress lying close. Pull each video towards the videos' mean curve: the loss falls."""
    rng = np.random.default_rng(2)
    b, f = 4, 16
    times = np.tile(np.linspace(0, 1, f, endpoint=False), (b, 1))
    curve = np.stack([np.cos(3 * times), np.sin(3 * times), times], axis=-1)
    videos = curve + 0.3 * rng.normal(size=curve.shape)
    mean = videos.mean(axis=0, keepdims=True)
    t = torch.tensor(times)
    losses = [
        tcc_loss(torch.tensor(mean + s * (videos - mean)), t, 0.1, kind="classification").item()
        for s in (1.0, 0.5, 0.25, 0.1)
    ]
    assert all(a > b for a, b in zip(losses[:-1], losses[1:], strict=True)), losses
    # within-video order is invisible to it (a property, checked so the test above cannot
    # be passed by a loss that secretly reads time)
    shuffled = np.stack([videos[i, rng.permutation(f)] for i in range(b)])
    same = tcc_loss(torch.tensor(shuffled), t, 0.1, kind="classification").item()
    assert abs(same - losses[0]) < 1e-9 * abs(losses[0]) + 1e-12


def test_tcn_loss_prefers_temporal_neighbours():
    a = torch.tensor([[1.0, 0.0]])
    near, far = torch.tensor([[0.9, 0.1]]), torch.tensor([[-1.0, 0.2]])
    assert tcn_loss(a, near, far).item() == 0.0
    assert tcn_loss(a, far, near).item() > 0.0


def test_tcc_needs_two_sequences():
    with pytest.raises(ValueError):
        tcc_loss(torch.zeros(1, 4, 3), torch.zeros(1, 4))

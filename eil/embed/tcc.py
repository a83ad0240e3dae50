"""Temporal cycle-consistency loss (Dwibedi et al. 2019; EIL paper eq. 1), and the TCN
baseline's time-contrastive loss (Sermanet et al. 2018, single view).

TCC, for every ordered pair of sequences (U, V) and every sampled frame u_i of U:

    alpha_j = softmax_j( -||u_i - v_j||^2 / temperature )        soft nearest neighbour
    v~      = sum_j alpha_j v_j
    beta_k  = softmax_k( -||v~ - u_k||^2 / temperature )          cycle back to U
    mu      = sum_k beta_k t_k                                   predicted (normalised) time
    var     = sum_k beta_k (t_k - mu)^2
    loss    = (t_i - mu)^2 / var + lambda * log(var)             computed via log(var)

t_k are frame indices divided by the sequence length. The classification variant uses
-log beta_i instead (the cycle should come back to frame i itself).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def tcc_loss(
    embs: torch.Tensor,
    times: torch.Tensor,
    temperature: float = 0.1,
    variance_lambda: float = 1e-3,
    kind: str = "regression",
) -> torch.Tensor:
    """Mean TCC loss over all ordered pairs of the B sequences in ``embs`` (B, F, D);
    ``times`` (B, F) are the frames' normalised time indices."""
    b, f, _ = embs.shape
    if b < 2:
        raise ValueError("TCC needs at least two sequences per batch")
    pairs = [(i, j) for i in range(b) for j in range(b) if i != j]
    ui = torch.tensor([p[0] for p in pairs], device=embs.device)
    vj = torch.tensor([p[1] for p in pairs], device=embs.device)
    u, v, t = embs[ui], embs[vj], times[ui]  # (P, F, D), (P, F, D), (P, F)
    alpha = torch.softmax(-torch.cdist(u, v).pow(2) / temperature, dim=-1)  # (P, F, F)
    v_tilde = alpha @ v  # (P, F, D)
    logits = -torch.cdist(v_tilde, u).pow(2) / temperature  # (P, F, F): beta before softmax
    if kind == "classification":
        labels = torch.arange(f, device=embs.device).expand(len(pairs), f)
        return F.cross_entropy(logits.reshape(-1, f), labels.reshape(-1))
    if kind != "regression":
        raise ValueError(f"unknown TCC loss kind {kind!r}")
    beta = torch.softmax(logits, dim=-1)
    mu = (beta * t[:, None, :]).sum(-1)  # (P, F)
    var = (beta * (t[:, None, :] - mu[..., None]).pow(2)).sum(-1)
    log_var = torch.log(var.clamp_min(1e-12))
    loss = torch.exp(-log_var) * (t - mu).pow(2) + variance_lambda * log_var
    return loss.mean()


def tcn_loss(
    anchor: torch.Tensor, positive: torch.Tensor, negative: torch.Tensor, margin: float = 0.2
) -> torch.Tensor:
    """Triplet loss on L2-normalised embeddings: a frame is closer to a temporal neighbour
    (positive) than to a frame further away in time (negative) by ``margin``."""
    a, p, n = (F.normalize(x, dim=-1) for x in (anchor, positive, negative))
    return F.relu((a - p).pow(2).sum(-1) - (a - n).pow(2).sum(-1) + margin).mean()

"""Where an ``eil run`` folder keeps what (eil/stages/run.py's docstring draws the tree):
the folders of its encoder candidates, the one its alignment kept, its policies' names."""

from __future__ import annotations

from pathlib import Path

from eil.runs import read_json

# the encoder objective each method reads ("": TCC's folders, "-tcn": TCN's): EIL and TCN
# through their alignments, RL through its reward; Random, BC, the Oracle and RIL-Co read none
READS_ENCODER = {"eil": "", "rl": "", "tcn": "-tcn"}


def encoder_suffix(k: int, loss: str = "") -> str:
    """The folder suffix of a run's k-th encoder candidate (``loss``: "" for TCC, "-tcn"):
    embed{suffix}/, temporal{suffix}/, embeddings{suffix}.npz."""
    return f"{loss}-c{k}" if k else loss


def chosen_encoder(run: Path, loss: str = "") -> int:
    """The encoder candidate a run's align stage kept (0 before it ran, or without
    candidates)."""
    report = Path(run) / f"align{loss}" / "report.json"
    return read_json(report).get("encoder_candidate", 0) if report.is_file() else 0


def final_encoder(run: Path, suffix: str) -> Path:
    """The encoder a run's embeddings{suffix}.npz came from: its temporal head where it has
    one."""
    temporal = Path(run) / f"temporal{suffix}"
    return temporal if temporal.is_dir() else Path(run) / f"embed{suffix}"


def policy_name(method: str, k: int) -> str:
    """The folder name of ``method``'s policy from its k-th training seed (k = 0: the
    method's own name, as a run of one seed has it)."""
    return method if k == 0 else f"{method}-s{k}"


def split_policy_name(name: str) -> tuple[str, int]:
    """``policy_name``'s inverse: the method and the training seed of a policy folder."""
    method, _, k = name.partition("-s")
    return method, int(k or 0)

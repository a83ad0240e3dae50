"""How three label-free rules choose among an ``eil run``'s encoder candidates, each scored
by the labels (which only score): the label-free score alone, the score plus agreement with
the encoders' consensus (what ``eil/align/choose.py`` ranks by), and the consensus itself
as the selection. Beside them, the candidate the labels rate best.

    python scripts/encoder_choice_study.py RUN [RUN ...]

Each RUN is an ``eil run`` folder aligned with several encoders (its embeddings*.npz and
data/extraneous.h5 present); eil/align/choose.py runs again with the recorded options.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from study_table import print_table

from eil.align.choose import choose, consensus, encoder_bests
from eil.align.files import load_embeddings
from eil.align.metrics import selection_metrics
from eil.align.uva import UVAConfig
from eil.data.dataset import Dataset


def study(run: Path) -> list[str]:
    """One markdown row per rule for ``run``."""
    data = run / "data" / "extraneous.h5"
    report = json.loads((run / "align" / "report.json").read_text())
    encodings = [load_embeddings(Path(p), data) for p in report["encoder_embeddings"]]
    with Dataset(data) as ds:
        labels = [ep.extraneous for ep in ds]
    options = list({UVAConfig(**c["options"]): None for c in report["candidates"]})
    best, tried = choose(encodings, options)  # what eil chooses, and every candidate
    voters = encoder_bests(tried)
    agreed = consensus([c.alignment.keep for c in voters])
    keeps = [c.alignment.keep for c in tried]

    def cell(keep) -> str:
        m = selection_metrics(keep, labels)["overall"]
        left, kept = m["extraneous_share_after"], m["task_kept"]
        bar = "yes" if left <= 0.05 and kept >= 0.85 else "no"
        return f"{100 * left:.1f} % | {100 * kept:.1f} % | {bar}"

    def name(i: int) -> str:
        c, base = tried[i], tried[0].options.model_dump()
        diff = ", ".join(f"{k} {v}" for k, v in c.options.model_dump().items() if v != base[k])
        return f"encoder {c.encoder}" + (f", {diff}" if diff else "")

    score = int(np.argmax([c.score for c in tried]))
    rated = [selection_metrics(k, labels)["overall"] for k in keeps]
    labels_pick = int(np.argmax([m["task_kept"] - m["extraneous_share_after"] for m in rated]))
    return [
        f"| `{run.name}` | score | {name(score)} | {cell(keeps[score])} |",
        f"| | score + agreement | {name(best)} | {cell(keeps[best])} |",
        f"| | consensus of {len(voters)} encoders | - | {cell(agreed)} |",
        f"| | labels' pick (scores only) | {name(labels_pick)} | {cell(keeps[labels_pick])} |",
    ]


def main(runs: list[str]) -> None:
    print_table(["run", "rule", "candidate", "extraneous left", "task kept", "bar"], runs, study)


if __name__ == "__main__":
    main(sys.argv[1:])

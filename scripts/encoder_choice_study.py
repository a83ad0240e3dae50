"""How three label-free rules choose among an ``eil run``'s encoder candidates, each scored
by the labels (which only score): the label-free score alone, the score plus agreement with
the encoders' consensus (what ``eil/align/choose.py`` ranks by), and the consensus itself
as the selection. Beside them, the candidate the labels rate best.

    python scripts/encoder_choice_study.py RUN [RUN ...]

Each RUN is an ``eil run`` folder aligned with several encoders (its embeddings*.npz and
data/extraneous.h5 present); UVA runs again with each candidate's recorded options.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from eil.align.choose import consensus, iou
from eil.align.files import load_embeddings
from eil.align.metrics import selection_metrics
from eil.align.uva import UVAConfig, uva_alignment
from eil.data.dataset import Dataset


def study(run: Path) -> list[str]:
    """One markdown row per rule for ``run``."""
    data = run / "data" / "extraneous.h5"
    report = json.loads((run / "align" / "report.json").read_text())
    encodings = [load_embeddings(Path(p), data) for p in report["encoder_embeddings"]]
    with Dataset(data) as ds:
        labels = [ep.extraneous for ep in ds]
    tried = report["candidates"]
    keeps = [uva_alignment(encodings[c["encoder"]], UVAConfig(**c["options"])).keep for c in tried]
    best: dict[int, int] = {}
    for i, c in enumerate(tried):
        if c["encoder"] not in best or c["score"] > tried[best[c["encoder"]]]["score"]:
            best[c["encoder"]] = i
    agreed = consensus([keeps[i] for i in best.values()])
    agreement = [iou(k, agreed) for k in keeps]

    def cell(keep) -> str:
        m = selection_metrics(keep, labels)["overall"]
        left, kept = m["extraneous_share_after"], m["task_kept"]
        bar = "yes" if left <= 0.05 and kept >= 0.85 else "no"
        return f"{100 * left:.1f} % | {100 * kept:.1f} % | {bar}"

    def name(i: int) -> str:
        c, base = tried[i], tried[0]["options"]
        diff = ", ".join(f"{k} {v}" for k, v in c["options"].items() if v != base[k])
        return f"encoder {c['encoder']}" + (f", {diff}" if diff else "")

    score = int(np.argmax([c["score"] for c in tried]))
    both = int(np.argmax([c["score"] + a for c, a in zip(tried, agreement, strict=True)]))
    rated = [m["task_kept"] - m["extraneous_share_after"] for m in (c["metrics"] for c in tried)]
    labels_pick = int(np.argmax(rated))
    return [
        f"| `{run.name}` | score | {name(score)} | {cell(keeps[score])} |",
        f"| | score + agreement | {name(both)} | {cell(keeps[both])} |",
        f"| | consensus of {len(best)} encoders | - | {cell(agreed)} |",
        f"| | labels' pick (scores only) | {name(labels_pick)} | {cell(keeps[labels_pick])} |",
    ]


def main(runs: list[str]) -> None:
    print("| run | rule | candidate | extraneous left | task kept | bar |")
    print("|---|---|---|---|---|---|")
    for run in runs:
        for row in study(Path(run)):
            print(row, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])

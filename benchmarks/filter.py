"""``eil filter`` against aligning everything again: new demos joined to an aligned run (its
encoder and its recorded UVA walks) versus embedding the old and new demos and aligning all
of them together with the run's options. Compares the new demos' label metrics both ways
(issue 20 asks for within 2 points) and the time of each, and prints one JSON line last.

    python benchmarks/filter.py --run RUN --data NEW.h5 [--out DIR]

RUN: an ``eil run`` folder aligned with UVA (``--until align`` suffices); NEW.h5: more demos
of its task with labels (``eil collect --task T --episodes 20 --seed S``, S not a seed RUN
collected from).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from eil.align.metrics import selection_metrics
from eil.align.uva import UVAConfig, uva_alignment
from eil.data.dataset import Dataset
from eil.embed.encode import encode
from eil.runs import read_json
from eil.stages.filter import filter_demos


def _labels(path: Path) -> list:
    with Dataset(path) as ds:
        return [ep.extraneous for ep in ds]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--run", type=Path, required=True)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument(
        "--out", type=Path, default=None, help="the filter's folder (a temporary one)"
    )
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp()) / "filtered"

    t0 = time.perf_counter()
    joined = filter_demos(args.run, args.data, out, force=True)["metrics"]["overall"]
    t_join = time.perf_counter() - t0

    old_data = args.run / "data" / "extraneous.h5"
    encoder = args.run / "temporal" if (args.run / "temporal").is_dir() else args.run / "embed"
    options = UVAConfig(**read_json(args.run / "align" / "report.json")["options"])
    t0 = time.perf_counter()
    old, new = encode(encoder, old_data), encode(encoder, args.data)
    keep = uva_alignment(old + new, options).keep
    t_all = time.perf_counter() - t0
    together = selection_metrics(keep[len(old) :], _labels(args.data))["overall"]

    def figures(m: dict) -> dict:
        return {k: round(m[k], 4) for k in ("extraneous_share_after", "task_kept")}

    print(
        json.dumps(
            {
                "joined": {**figures(joined), "seconds": round(t_join, 1)},
                "together": {**figures(together), "seconds": round(t_all, 1)},
                "points_apart": {
                    k: round(100 * abs(joined[k] - together[k]), 2)
                    for k in ("extraneous_share_after", "task_kept")
                },
                "old_demos": len(old),
                "new_demos": len(new),
            }
        )
    )


if __name__ == "__main__":
    main()

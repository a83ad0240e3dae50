"""UVA time as the number of demos K and frames T grow (D = 32, synthetic demos with one
excursion each), vectorised against the plain-loop implementation of the same algorithm
(tests/uva_naive.py), whose masks it must match (frame agreement >= 99 %: float32 distances
from a matrix product can flip a near-tie that the loop's direct differences do not).

The plain loop costs O(V x K x T) Python-level distance evaluations a round (V voters), so it
is timed on smaller cases only and scaled to K = 1000, T = 100 by that cost: measured on
(K0, T0), the estimate is t0 x (K V T) / (K0 V0 T0) x rounds / rounds0, with the rounds of each
case counted by the vectorised run.

    python benchmarks/align.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from eil.align import UVAConfig, uva_alignment

# the plain-loop UVA and the synthetic demos are test code (tests/), shared with test_uva
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from synthetic_demos import synthetic_demos  # noqa: E402
from uva_naive import uva_loop  # noqa: E402

D = 32
VOTERS = 64


def timed(fn, *args, **kw):
    t0 = time.perf_counter()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="skip the largest cases")
    args = parser.parse_args()

    sizes = [(10, 50), (100, 50), (100, 100), (300, 100), (1000, 50), (1000, 100)]
    if args.quick:
        sizes = sizes[:3]
    table = []
    for k, t in sizes:
        embs, _ = synthetic_demos(k, length=t, dim=D, where="random", seed=k + t)
        a, secs = timed(uva_alignment, embs, UVAConfig(max_voters=VOTERS))
        rounds = int(max(s[-1] for s in a.steps))
        table.append({"K": k, "T": t, "seconds": round(secs, 3), "rounds": rounds})
        print(json.dumps(table[-1]), flush=True)

    # plain-loop baseline on a small case, checked equal, then scaled by its cost
    k0, t0 = 24, 50
    embs, _ = synthetic_demos(k0, length=t0, dim=D, where="random", seed=1)
    a, _ = timed(uva_alignment, embs, UVAConfig(max_voters=VOTERS))
    b, base_secs = timed(uva_loop, embs, max_voters=VOTERS)
    # the same algorithm; float32 matrix-product distances can flip a near-tie, so compare
    # frame by frame
    agreement = float(np.mean(np.concatenate(a.keep) == np.concatenate(b)))
    assert agreement >= 0.99, f"loop and vectorised UVA disagree on {1 - agreement:.1%} of frames"
    rounds0 = int(max(s[-1] for s in a.steps))
    big = next((r for r in table if (r["K"], r["T"]) == (1000, 100)), None)
    v0 = min(VOTERS, k0)
    scale = (
        (1000 * VOTERS * 100)
        / (k0 * v0 * t0)
        * ((big or {"rounds": 2 * rounds0})["rounds"] / rounds0)
    )
    result = {
        "uva_s_k1000_t100": big["seconds"] if big else None,
        "baseline_s_k1000_t100": round(base_secs * scale, 1),
        "baseline_measured": {"K": k0, "T": t0, "seconds": round(base_secs, 3), "rounds": rounds0},
        "baseline_frame_agreement": agreement,
        "max_voters": VOTERS,
        "scaling": table,
    }
    if big:
        result["speedup"] = round(result["baseline_s_k1000_t100"] / big["seconds"], 1)
    print(json.dumps(result))


if __name__ == "__main__":
    main()

"""Collection throughput at 84x84: fast render path (collision meshes as visuals, the default)
against the full-visual path (the .dae meshes), both with the same number of workers,
end to end (process start, simulation, rendering, HDF5 writing).

    python benchmarks/collect.py [--workers 2] [--episodes 40] [--baseline-episodes 4]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from eil.data.dataset import Dataset
from eil.stages.collect import collect, make_config


def frames_per_second(render: str, episodes: int, workers: int, task: str) -> float:
    config = make_config(task, episodes=episodes, render=render, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.h5"
        start = time.perf_counter()
        collect(config, out, workers=workers)
        elapsed = time.perf_counter() - start
        with Dataset(out) as ds:
            frames = ds.summary()["frames"]
    return frames / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--baseline-episodes", type=int, default=4)
    parser.add_argument("--task", default="reach")
    args = parser.parse_args()
    fast = frames_per_second("fast", args.episodes, args.workers, args.task)
    print(f"fast render path:   {fast:8.1f} frames/s ({args.workers} workers)")
    visual = frames_per_second("visual", args.baseline_episodes, args.workers, args.task)
    print(f"visual render path: {visual:8.1f} frames/s ({args.workers} workers)")
    print(
        json.dumps(
            {
                "frames_per_s": round(fast, 1),
                "baseline_frames_per_s": round(visual, 1),
                "speedup": round(fast / visual, 2),
                "workers": args.workers,
                "image_size": 84,
                "task": args.task,
            }
        )
    )


if __name__ == "__main__":
    main()

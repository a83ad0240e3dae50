"""Where a discrete policy's moves differ from its expert's, on the held-out demos it was
validated on (the last ``val_demos`` of its dataset): the confusion of the six moves, and
how many of the wrong moves sit next to a frame where the expert changes its move (a phase
switch) against how many such frames there are.

usage: python scripts/move_confusion.py POLICY_RUN DATA.h5 [--val-demos 4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from eil.data.dataset import Dataset
from eil.policy.data import load_frames
from eil.policy.train import load_policy
from eil.robots.actions import DISCRETE_MOVES


def confusion(policy: Path, data: Path, val_demos: int) -> dict:
    model, blob = load_policy(policy)
    if model.config.action_space != "discrete":
        raise SystemExit(f"{policy}: a policy of {model.config.action_space} actions, not moves")
    with Dataset(data) as ds:
        n = len(ds)
    frames = load_frames(data, list(range(n - val_demos, n)))
    states = (frames.states - blob["state_mean"]) / blob["state_std"]
    with torch.no_grad():
        out = model(frames.rgb, states)
    pred = out.view(len(out), model.config.chunk, -1)[:, 0].argmax(-1).numpy()
    true = frames.actions.numpy()
    matrix = np.zeros((6, 6), int)
    np.add.at(matrix, (true, pred), 1)
    same_demo = frames.demo[1:] == frames.demo[:-1]
    changes = same_demo & (true[1:] != true[:-1])
    at_switch = np.r_[False, changes] | np.r_[changes, False]  # either side of a change
    wrong = pred != true
    return {
        "moves": list(DISCRETE_MOVES),
        "confusion (rows: expert, columns: policy)": matrix.tolist(),
        "accuracy": float((~wrong).mean()),
        "frames": len(true),
        "frames at a switch": int(at_switch.sum()),
        "wrong moves": int(wrong.sum()),
        "wrong moves at a switch": int((wrong & at_switch).sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", type=Path)
    parser.add_argument("data", type=Path)
    parser.add_argument("--val-demos", type=int, default=4)
    args = parser.parse_args()
    print(json.dumps(confusion(args.policy, args.data, args.val_demos), indent=1))


if __name__ == "__main__":
    main()

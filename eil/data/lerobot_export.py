"""Export an eil dataset to a LeRobotDataset (v3.0), through the ``lerobot`` package itself.

An optional extra (``pip install -e '.[lerobot]'``): lerobot's releases require torch below
2.11, so the extra installs torch 2.10 (inside eil's cap). This module imports lerobot at
its top, so only ``eil export --format lerobot`` loads it.

Each demo is an episode at the sim's control rate. Features: ``observation.image`` (the
camera, stored as images, not videos: no codec needed), ``observation.state`` (gripper
position, m, and velocity, m/s), ``observation.joint_pos`` (rad), ``action`` (float, in
units of step_m, a discrete move as its unit vector: ``eil.data.export.float_actions``),
with a selection ``extraneous_pred`` (1: the selection dropped the frame) and, where the
dataset has them, the ``extraneous`` labels. The units are in each feature's ``names``
and in ``meta/eil.json``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from eil import EilError
from eil.data.dataset import Dataset
from eil.data.export import UNITS, float_actions, selected_demos

CONTROL_HZ = 25  # frames a second: the sim's control step is 0.04 s (eil/sim/robot.py)


def features(image_size: int, selection: bool, labelled: bool) -> dict:
    """The LeRobot features of an export."""
    out = {
        "observation.image": {
            "dtype": "image",
            "shape": (image_size, image_size, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.state": {
            "dtype": "float32",
            "shape": (6,),
            "names": ["x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s"],
        },
        "observation.joint_pos": {
            "dtype": "float32",
            "shape": (7,),
            "names": [f"joint{i}_rad" for i in range(1, 8)],
        },
        "action": {"dtype": "float32", "shape": (3,), "names": ["dx_step", "dy_step", "dz_step"]},
    }
    for key, present in (("extraneous_pred", selection), ("extraneous", labelled)):
        if present:
            out[key] = {"dtype": "int64", "shape": (1,), "names": [key]}
    return out


def export_lerobot(
    data: Path,
    out: Path,
    keep: list[np.ndarray] | None = None,
    *,
    kept_only: bool = True,
    force: bool = False,
) -> dict:
    """Write ``data`` as a LeRobotDataset in the folder ``out`` (with ``keep``: only the kept
    frames, or every frame with its ``extraneous_pred``); built beside ``out`` and moved
    into place when complete."""
    data, out = Path(data), Path(out)
    if out.exists():
        if not force:
            raise EilError(f"{out} already exists (use --force to replace an earlier export)")
        if not (out / "meta" / "eil.json").is_file():
            raise EilError(f"{out} exists and is not an eil export: --force replaces only those")
    partial = out.with_name(f".{out.name}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    with Dataset(data) as ds:
        attrs = ds.attrs
        kind, step_m = attrs["action_space"], float(attrs["step_m"])
        labelled = all(ep.extraneous is not None for ep in ds)
        dataset = LeRobotDataset.create(
            repo_id=f"eil/{attrs.get('task')}",
            fps=CONTROL_HZ,
            features=features(
                int(attrs["image_size"]), keep is not None and not kept_only, labelled
            ),
            root=partial,
            robot_type="franka_panda",
            use_videos=False,
        )
        written, left_out = _episodes(dataset, ds, keep, kept_only, kind, step_m, labelled)
        dataset.finalize()
    meta = {
        "source": str(data),
        "frames": "kept only" if keep is not None and kept_only else "all",
        "demos_left_out": left_out,
        "action_space": kind,
        "step_m": step_m,
        "units": UNITS,
    }
    (partial / "meta" / "eil.json").write_text(json.dumps(meta, indent=2))
    if out.exists():
        shutil.rmtree(out)
    partial.rename(out)
    return {
        "path": str(out),
        "demos": written,
        "frames": dataset.num_frames,
        "demos_left_out": left_out,
    }


def _episodes(dataset, ds, keep, kept_only, kind, step_m, labelled) -> tuple[int, list[int]]:
    written, left_out = 0, []
    task = f"{ds.attrs.get('task')} (eil)"
    for _, ep, mask, frames in selected_demos(ds, keep, kept_only, left_out):
        rgb, actions = ep.rgb[frames], float_actions(ep.actions[frames], kind, step_m)
        state = np.concatenate([ep.obs("ee_pos"), ep.obs("ee_vel")], 1)[frames].astype(np.float32)
        joints = ep.obs("joint_pos")[frames].astype(np.float32)
        labels = ep.extraneous
        for j, t in enumerate(frames):
            frame = {
                "observation.image": rgb[j],
                "observation.state": state[j],
                "observation.joint_pos": joints[j],
                "action": actions[j],
                "task": task,
            }
            if keep is not None and not kept_only:
                frame["extraneous_pred"] = np.array([int(not mask[t])], np.int64)
            if labelled:
                frame["extraneous"] = np.array([int(labels[t])], np.int64)
            dataset.add_frame(frame)
        dataset.save_episode()
        written += 1
    return written, left_out

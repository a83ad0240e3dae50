"""Export an eil dataset, cleaned by a selection or not, to robomimic's HDF5 layout.

robomimic (and the tools that read its files) expect::

    /data                  attrs: total (frames in all demos), env_args (JSON: env_name,
                                  env_type, env_kwargs)
    /data/demo_<i>         attrs: num_samples
    /data/demo_<i>/obs/<key>      (N, ...) per-frame observations
    /data/demo_<i>/actions        (N, 3) float32
    /data/demo_<i>/rewards, dones (N,)
    /mask/<filter key>     names of the demos in a subset (robomimic's filter keys)

What eil adds, as robomimic tolerates: the observations keep eil's names (``rgb``,
``ee_pos``, ``ee_vel``, ``joint_pos``), ``/data`` holds eil's attributes and the units of
every array (``units``, JSON), and each demo its eil ``source`` (dataset and demo). Discrete
moves become the unit vector of the move (robomimic's actions are float vectors), the move
index kept beside them as ``actions_discrete``. ``rewards`` are 0 but on a successful demo's
last frame, ``dones`` 1 on the last frame.

With a selection, either only its kept frames are written (``kept_only``; a demo left with
no frame is left out, and ``/data`` says which), or every frame with its ``extraneous_pred``
(the selection dropped it). Ground-truth ``extraneous`` labels go along where the dataset
has them.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from eil import EilError, interrupts
from eil.data.dataset import AtomicH5File, Dataset, check_writable
from eil.files import output_lock
from eil.robots.actions import ActionSpace

ENV_TYPE_GYM = 2  # robomimic's EnvType.GYM_TYPE: an env robomimic does not build itself
UNITS = {
    "obs/rgb": "uint8 RGB, (H, W, 3)",
    "obs/ee_pos": "m, gripper position in the robot's base frame",
    "obs/ee_vel": "m/s, gripper velocity in the base frame",
    "obs/joint_pos": "rad, the arm's 7 joints",
    "actions": "gripper displacement per step in units of step_m (m), base frame, in [-1, 1]",
    "actions_discrete": "index into front, back, left, right, up, down",
    "extraneous_pred": "bool, the selection dropped the frame",
    "extraneous": "bool, ground-truth label of an injected extraneous frame",
}
OBS_KEYS = ("rgb", "ee_pos", "ee_vel", "joint_pos")


def float_actions(actions: np.ndarray, kind: str, step_m: float) -> np.ndarray:
    """(N, 3) float32 actions in units of ``step_m``: continuous ones as they are, a
    discrete move as its unit vector (``ActionSpace``, the one meaning of an action)."""
    if kind == "continuous":
        return np.asarray(actions, np.float32)
    space = ActionSpace(kind, step_m)
    return np.stack([space.to_displacement(a) / step_m for a in actions]).astype(np.float32)


def selected_demos(ds: Dataset, keep, kept_only: bool, left_out: list[int]):
    """Per demo of ``ds`` with a frame to write: (index, episode, its keep mask, the frames
    to write); the indices of demos left with none are appended to ``left_out``. A Ctrl-C
    is taken between demos."""
    for i, ep in enumerate(ds):
        interrupts.raise_if_interrupted()
        mask = np.ones(len(ep), bool) if keep is None else keep[i]
        frames = np.flatnonzero(mask) if kept_only else np.arange(len(ep))
        if len(frames) == 0:
            left_out.append(i)
            continue
        yield i, ep, mask, frames


def export_robomimic(
    data: Path,
    out: Path,
    keep: list[np.ndarray] | None = None,
    *,
    kept_only: bool = True,
    force: bool = False,
) -> dict:
    """Write ``data`` (with ``keep``: one bool mask per demo) to ``out`` in robomimic's
    layout; returns what was written (demos, frames, demos left out). As ``DatasetWriter``:
    ``out`` appears complete or not at all, one writer at a time, a Ctrl-C deferred while
    h5py writes and taken between demos."""
    data, out = Path(data), Path(out)
    with output_lock(out), Dataset(data) as ds:
        check_target(out, data, force)
        with AtomicH5File(out, replace=force) as h5:
            summary = _write(h5.file, ds, keep, kept_only)
    return {"path": str(out), **summary}


def check_target(out: Path, data: Path, force: bool) -> None:
    """Refuse to write over the source dataset, and with ``force`` over anything but an
    earlier export (a user's own file is never replaced)."""
    if out.exists() and out.resolve() == data.resolve():
        raise EilError(f"{out} is the dataset being exported: choose another --out")
    check_writable(out, force)
    if out.exists():
        try:
            with h5py.File(out, "r") as f:
                ours = "eil_source" in f.get("data", {}).attrs
        except OSError:
            ours = False
        if not ours:
            raise EilError(f"{out} exists and is not an eil export: --force replaces only those")


def _write(f: h5py.File, ds: Dataset, keep, kept_only: bool) -> dict:
    attrs = ds.attrs
    kind, step_m = attrs["action_space"], float(attrs["step_m"])
    root = f.create_group("data")
    left_out, total = [], 0
    for i, ep, mask, frames in selected_demos(ds, keep, kept_only, left_out):
        with interrupts.deferred():
            g = root.create_group(f"demo_{i - len(left_out)}")
            _write_demo(g, ep, frames, None if keep is None else ~mask[frames], kind, step_m)
            g.attrs["source"] = json.dumps({"dataset": str(ds.path), "demo": i})
        total += len(frames)
    written = len(ds) - len(left_out)
    with interrupts.deferred():
        root.attrs["total"] = total
        task = attrs.get("task")
        env_kwargs = {
            "task": task,
            "robot": attrs.get("robot"),
            "image_size": attrs.get("image_size"),
        }
        root.attrs["env_args"] = json.dumps(
            {
                "env_name": f"eil-{task}",
                "env_type": ENV_TYPE_GYM,
                "env_kwargs": {**env_kwargs, "action_space": kind, "step_m": step_m},
            }
        )
        root.attrs["units"] = json.dumps(UNITS)
        root.attrs["eil_source"] = str(ds.path)
        root.attrs["eil_frames"] = "kept only" if keep is not None and kept_only else "all"
        root.attrs["eil_demos_left_out"] = json.dumps(left_out)
        names = np.array([f"demo_{j}" for j in range(written)], dtype="S")
        f.create_group("mask").create_dataset("all", data=names)
    return {"demos": written, "frames": total, "demos_left_out": left_out}


def _write_demo(g, ep, frames, dropped, kind: str, step_m: float) -> None:
    """One demo's arrays at ``frames`` (ascending indices) into the group ``g``;
    ``dropped``: per written frame, whether the selection dropped it (None: no selection)."""
    n = len(frames)
    g.attrs["num_samples"] = n
    obs = g.create_group("obs")
    for key in OBS_KEYS:
        if key == "rgb":
            obs.create_dataset(key, data=ep.rgb[frames], compression="lzf", chunks=True)
        else:
            obs.create_dataset(key, data=ep.obs(key)[frames].astype(np.float32))
    actions = ep.actions[frames]
    g.create_dataset("actions", data=float_actions(actions, kind, step_m))
    if kind == "discrete":
        g.create_dataset("actions_discrete", data=actions.astype(np.int64))
    rewards = np.zeros(n, np.float32)
    rewards[-1] = float(bool(ep.attrs.get("success", False)))
    dones = np.zeros(n, np.int64)
    dones[-1] = 1
    g.create_dataset("rewards", data=rewards)
    g.create_dataset("dones", data=dones)
    if dropped is not None:
        g.create_dataset("extraneous_pred", data=dropped)
    labels = ep.extraneous
    if labels is not None:
        g.create_dataset("extraneous", data=labels[frames])
